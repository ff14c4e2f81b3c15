"""Drivers for the other masters the interop tests compare against: libcosim (libcosimpy) and fmpy.simulate_fmu."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

NS = 1_000_000_000


def libcosim():
    """The libcosimpy modules, quiet; the test is skipped when libcosimpy is not installed."""
    import pytest

    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    from libcosimpy import CosimExecution, CosimManipulator, CosimObserver, CosimSlave
    return CosimExecution, CosimManipulator, CosimObserver, CosimSlave


def _refs(execution, index: int) -> dict[str, int]:
    return {v.name.decode(): v.reference for v in execution.slave_variables(index)}


def libcosim_fmu(fmu: Path, step: float, inputs: Mapping[str, np.ndarray], outputs: Sequence[str],
                 parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """Run one FMI 2.0 FMU in libcosim with inputs[name][k] held over step k; outputs after each step (n x m)."""
    ex_mod, man_mod, obs_mod, slave_mod = libcosim()
    n = len(next(iter(inputs.values())))
    ex = ex_mod.CosimExecution.from_step_size(step_size=int(round(step * NS)))
    slave = slave_mod.CosimLocalSlave(fmu_path=str(fmu), instance_name="fmu")
    if not slave.ptr():
        raise RuntimeError(f"libcosim cannot load {fmu}")
    index = ex.add_local_slave(slave)
    refs = _refs(ex, index)
    for name, value in (parameters or {}).items():
        ex.real_initial_value(index, refs[name], float(value))
    for name, values in inputs.items():
        ex.real_initial_value(index, refs[name], float(values[0]))
    observer = obs_mod.CosimObserver.create_last_value()
    ex.add_observer(observer)
    manipulator = man_mod.CosimManipulator.create_override()
    ex.add_manipulator(manipulator)
    names = list(inputs)
    in_refs = [refs[k] for k in names]
    out_refs = [refs[k] for k in outputs]
    rows = np.empty((n, len(outputs)))
    for k in range(n):
        manipulator.slave_real_values(index, in_refs, [float(inputs[name][k]) for name in names])
        ex.step(1)
        rows[k] = observer.last_real_values(index, out_refs)
    return rows


def libcosim_ssp(ssp: Path, step: float, n_steps: int, signals: Sequence[tuple[str, str]]) -> np.ndarray:
    """Run an SSP package in libcosim for n_steps; the signals (component, variable) after each step."""
    ex_mod, _, obs_mod, _ = libcosim()
    ex = ex_mod.CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * NS)))
    observer = obs_mod.CosimObserver.create_last_value()
    ex.add_observer(observer)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {name: _refs(ex, i) for name, i in index.items()}
    rows = np.empty((n_steps, len(signals)))
    for k in range(n_steps):
        ex.step(1)
        rows[k] = [observer.last_real_values(index[c], [refs[c][v]])[0] for c, v in signals]
    return rows


def fmpy_fmu(fmu: Path, step: float, inputs: Mapping[str, np.ndarray], outputs: Sequence[str],
             parameters: Mapping[str, float] | None = None) -> np.ndarray:
    """fmpy.simulate_fmu with the inputs as a table sampled at every communication point; rows after each step."""
    from fmpy import simulate_fmu

    n = len(next(iter(inputs.values())))
    table = np.zeros(n + 1, dtype=[("time", float)] + [(k, float) for k in inputs])
    table["time"] = np.arange(n + 1) * step
    for k, v in inputs.items():
        table[k][:n] = v
        table[k][n] = v[-1]
    result = simulate_fmu(str(fmu), start_time=0.0, stop_time=n * step, step_size=step, output_interval=step,
                          start_values=dict(parameters or {}), input=table, output=list(outputs))
    return np.column_stack([result[k] for k in outputs])[1:]


def isolated(fn, *args, timeout: float = 300.0):
    """fn(*args) in a fresh (spawned) Python process; its return value, or AssertionError with its traceback.

    Used for runs that load PythonFMU FMUs in-process: freed by fmpy or libcosim rather than by the engine,
    their libraries write into freed memory at exit and the process may abort in glibc (docs/interop.md),
    which must not take the test session down with it.
    """
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue, fn, args))
    proc.start()
    try:
        ok, value = queue.get(timeout=timeout)
    finally:
        proc.join(timeout=60)
        if proc.is_alive():
            proc.kill()
    if not ok:
        raise AssertionError(f"in the child process:\n{value}")
    return value


def _child(queue, fn, args) -> None:
    import traceback

    try:
        queue.put((True, fn(*args)))
    except BaseException:
        queue.put((False, traceback.format_exc()))
