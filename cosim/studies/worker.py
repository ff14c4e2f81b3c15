"""One run of a sweep, as a worker process (or the calling process, or a Dask worker) executes it.

Each worker keeps the systems it has built, keyed by scenario file, and reuses them from run to run: every
component is instantiated once per worker and reset (Component.reset) before every run. FMUs (in process, model
exchange or isolated) reset through fmi2Reset / fmi3Reset; Python components, the compiled ones too, return to
the state they had right after instantiation (PythonComponent.reset). Re-instantiating a native FMU thousands of
times leaks memory in some exporting tools; resetting does not. A system whose reset fails is freed and built
again. A system with a component that cannot reset (Component.can_reset false) is built afresh for every run.

The cache is per thread, so a Dask worker running several tasks at once never shares an instance.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import threading
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, CosimError, did_you_mean
from cosim.core.interrupts import die_with_parent
from cosim.studies.metrics import CompiledMetric, Metric, compile_metric, evaluate_metrics

__all__ = ["RunTask", "run_case", "run_kept", "forget_inherited", "clear_cache", "worker_stats"]


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run; plain data, so it pickles to any process or host."""

    case: int
    run_id: str
    scenario: str
    stop_time: float | None
    parameters: dict[str, Any]
    record: tuple[str, ...] | None
    metrics: tuple[Metric, ...]
    csv: str | None = None
    keep_csv: bool = True      # False: delete the per-run CSV when the run succeeds (keep failures only)
    reuse: bool = True
    timeout: float | None = None   # wall-clock limit of the run, s (status "timeout" past it)
    fingerprint: str = ""      # hash of everything the run depends on (cosim.studies.sweep.plan)
    system_key: str = ""       # hash of the resolved scenario and its files: a built system is reused only for it
    compiled: bool | None = None   # the variant of every Python component, forced (cosim.formats.variants)


@dataclass
class _Entry:
    """A built system kept by a worker between runs."""

    scenario: Any
    system: Any
    reusable: bool = True

    def free(self) -> None:
        for comp in self.system.components if self.system is not None else ():
            try:
                comp.free()
            except Exception:
                pass


_local = threading.local()
_stats_lock = threading.Lock()
_STATS = {"builds": 0, "instantiations": 0, "resets": 0, "runs": 0}


def _count(key: str, n: int = 1) -> None:
    with _stats_lock:
        _STATS[key] += n


def worker_stats() -> dict[str, int]:
    """Counters of this process: systems built, components instantiated, systems reset, runs done."""
    with _stats_lock:
        return dict(_STATS)


def _cache() -> dict[tuple, _Entry]:
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = {}
    return cache


def clear_cache() -> None:
    """Free every system this thread keeps (FMU instances, extracted folders)."""
    cache = _cache()
    for entry in cache.values():
        entry.free()
    cache.clear()


def forget_inherited() -> None:
    """In a forked child process: forget the systems the parent kept, without freeing them (their instances and
    extracted folders are the parent's); the child builds its own."""
    _local.cache = {}


def _split(parameters: dict[str, Any], scenario: Any) -> dict[str, dict[str, Any]]:
    by_comp: dict[str, dict[str, Any]] = {}
    for key, value in parameters.items():
        comp, _, var = key.partition(".")
        if comp not in scenario.components:
            raise ConfigError(f"parameter {key!r}: unknown component {comp!r}{did_you_mean(comp, scenario.components)}")
        by_comp.setdefault(comp, {})[var] = value
    return by_comp


def _build(task: RunTask) -> _Entry:
    from cosim.formats.load import load_scenario

    global _blas
    scenario = load_scenario(task.scenario, stop_time=task.stop_time, compiled=task.compiled)
    system = scenario.build()
    _blas = None    # the components may have loaded further numeric libraries
    _count("builds")
    entry = _Entry(scenario, system, reusable=task.reuse)
    if not task.reuse:
        return entry
    try:
        for comp in system.components:
            comp.instantiate()
            _count("instantiations")
        entry.reusable = all(comp.can_reset for comp in system.components)
    except BaseException:
        entry.free()
        raise
    return entry


_blas: Any = None


def _one_thread() -> Any:
    """A context that limits BLAS/OpenMP thread pools to one thread for a run.

    A run is sequential; thread pools woken for small matrices (scipy.linalg.expm in a component's
    initialisation) cost several times more than they save, and with parallel workers they oversubscribe
    the cores (measured: 26 ms per short paper run with OpenBLAS's default threads, 5 ms with one).
    """
    global _blas
    if _blas is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:
            return contextlib.nullcontext()
        _blas = ThreadpoolController()
    return _blas.limit(limits=1)


def _reset(entry: _Entry, task: RunTask) -> None:
    """Bring every component back to its post-construction state and apply this run's parameters."""
    overrides = _split(task.parameters, entry.scenario)
    for comp in entry.system.components:
        comp.reset()
    _count("resets")
    for name, values in overrides.items():
        spec = entry.scenario.components[name]
        merged = dataclasses.replace(spec, parameters={**spec.parameters, **values})
        merged.apply_parameters(entry.system.component(name))
    for name, spec in entry.scenario.components.items():
        if name not in overrides:
            spec.apply_parameters(entry.system.component(name))


def reload_components(scenario: Any) -> None:
    """Import again the modules of the scenario's Python component classes named by module (not file.py, which
    every build executes afresh): after their source changed, this process must not build from the old code."""
    import importlib
    import sys

    from cosim.studies.fingerprint import reload_project_modules

    for spec in scenario.components.values():
        reload_project_modules(spec)
        module = str(spec.cls or "").partition(":")[0]
        if module and not module.endswith(".py") and module in sys.modules and not module.startswith("cosim"):
            with contextlib.suppress(Exception):    # a failing import is reported by the build that follows
                importlib.reload(sys.modules[module])


def _key(task: RunTask) -> tuple:
    path = Path(task.scenario)
    return (str(path), (path.stat().st_mtime_ns, task.system_key), task.stop_time, task.reuse)


def _forget(task: RunTask) -> None:
    """Free the system a run was interrupted in (its components may be mid-call): the next run builds anew."""
    with contextlib.suppress(Exception):
        entry = _cache().pop(_key(task), None)
        if entry is not None:
            entry.free()


def _prepared(task: RunTask) -> tuple[Any, Any, bool]:
    """(scenario, system, reuse) ready for this task's run."""
    key = _key(task)
    cache = _cache()
    entry = cache.get(key)
    if entry is None:
        old = [k for k in cache if k[0] == key[0] and k[1] != key[1]]
        for k in old:                                       # the files changed: free the old system
            entry = cache.pop(k)
            entry.free()
            reload_components(entry.scenario)
        entry = cache[key] = _build(task)
    if not entry.reusable:
        if entry.system is not None:
            entry.free()
            entry.system = None
        overrides = _split(task.parameters, entry.scenario)
        comps = {n: dataclasses.replace(s, parameters={**s.parameters, **overrides.get(n, {})})
                 for n, s in entry.scenario.components.items()}
        scenario = dataclasses.replace(entry.scenario, components=comps)
        _count("builds")
        return scenario, scenario.build(), False
    try:
        _reset(entry, task)
    except ConfigError:
        raise
    except Exception:
        entry.free()
        del cache[key]
        entry = _build(task)
        cache[key] = entry
        _reset(entry, task)
    return entry.scenario, entry.system, True


_compiled: dict[tuple[Metric, ...], list[CompiledMetric]] = {}


def _metrics(metrics: tuple[Metric, ...]) -> list[CompiledMetric]:
    found = _compiled.get(metrics)
    if found is None:
        found = _compiled[metrics] = [compile_metric(m) for m in metrics]
    return found


_marker_dir: str | None = None


def init_pool_worker(marker_dir: str, master: int | None = None, main_thread: bool = False) -> None:
    """Initializer of local pool workers: each run is announced in `marker_dir` while it runs, so that after
    a worker crash the parent knows which run was in it. The worker stops when its `master` process is gone: a
    thread watches it, and (Linux, a pool made in the master's main thread) the kernel kills the worker even
    when it is stuck in C holding the GIL."""
    global _marker_dir
    _marker_dir = marker_dir
    Path(marker_dir, f"ready-{os.getpid()}").touch()
    parent = os.getppid() if master is None else master
    if main_thread:
        die_with_parent(parent)

    def orphaned() -> None:          # the master was killed (SIGKILL, OOM): stop, even in the middle of a run
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=orphaned, name="cosim-orphan-watch", daemon=True).start()


def _message(exc: BaseException) -> str:
    if isinstance(exc, CosimError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


_SHOWN: dict = {}   # the warnings registry of re-emitted warnings: each shown once per process, as Python does


def _first_warning(caught: list[warnings.WarningMessage]) -> str:
    """'; before it: <the first warning>' (a diverging run's numpy overflow, say), or ''."""
    if not caught:
        return ""
    w = caught[0]
    more = f" (and {len(caught) - 1} more)" if len(caught) > 1 else ""
    return f"; before it: {w.category.__name__}: {w.message} ({Path(w.filename).name}:{w.lineno}){more}"


def _run(task: RunTask, own_output: bool = False) -> Any:
    """The task's run on this thread's kept system (built on first use, else reset): the recorded DataFrame.
    own_output: record what the scenario's [output] records (its variables, its event rows), as run_scenario."""
    from cosim.master.execution import Execution, ExecutionOptions

    scenario, system, reuse = _prepared(task)
    out = scenario.output
    if own_output and out.fmi_log:
        raise ConfigError(f"{task.scenario}: [output] fmi_log: a kept system's run writes no FMI call log; "
                          "run it with run_scenario")
    record = out.variables if own_output else list(task.record) if task.record else None
    try:
        options = ExecutionOptions(record=record, csv=task.csv, every=out.every, keep=True, precision=out.precision,
                                   reuse=reuse, timeout=task.timeout, event_rows=own_output and out.events)
        execution = Execution(system, scenario.experiment, events=scenario.events, options=options)
        execution.execute()
    finally:
        if not reuse:
            for comp in system.components:
                comp.free()
    return execution.recorder.dataframe()


def run_kept(scenario: str | Path, parameters: dict[str, Any], stop_time: float | None = None,
             compiled: bool | None = None, csv: str | Path | None = None) -> Any:
    """One run of a scenario file with `parameters` ({"comp.var": value}) on the system this thread keeps for
    it, as a sweep's run: built and instantiated on first use, reset before every later run. The same rows as
    load_scenario(overrides=parameters) and run_scenario, without loading, building and instantiating the
    system every time (the report's comparison and robustness runs). Returns the recorded DataFrame; `csv`
    writes the run's CSV there. Raises what the run raises."""
    path = Path(scenario).resolve()
    task = RunTask(case=0, run_id="", scenario=str(path), stop_time=stop_time, parameters=dict(parameters),
                   record=None, metrics=(), csv=None if csv is None else str(csv),
                   system_key=f"compiled={compiled}", compiled=compiled)
    try:
        return _run(task, own_output=True)
    except BaseException:
        _forget(task)           # a failed run may leave its components mid-call: the next one builds anew
        raise


def run_case(task: RunTask) -> dict[str, Any]:
    """Run one case and return its result row; never raises for a failing run (the row says why)."""
    from cosim.master.execution import RunTimeout

    wall0 = time.perf_counter()
    marker = Path(_marker_dir, str(os.getpid())) if _marker_dir is not None else None
    if marker is not None:
        marker.write_text(task.run_id)
    row: dict[str, Any] = {"case": task.case, "run_id": task.run_id, "status": "ok", "error": "",
                           "metrics": {}, "worker": f"{socket.gethostname()}:{os.getpid()}", "csv": None}
    caught: list[warnings.WarningMessage] = []
    try:
        with _one_thread(), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            frame = _run(task)
            columns = {c: frame[c].to_numpy() for c in frame.columns}
            row["metrics"] = evaluate_metrics(_metrics(task.metrics), columns)
    except RunTimeout as exc:
        row["status"] = "timeout"
        row["error"] = str(exc)
        _forget(task)
    except KeyboardInterrupt:
        raise
    except Exception as exc:
        row["status"] = "failed"
        row["error"] = _message(exc) + _first_warning(caught)
        row["traceback"] = traceback.format_exc()    # from the worker's process: the master shows it under --debug
        caught = []                                  # a failed run's warnings belong to its failure, not the terminal
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, registry=_SHOWN)
    if task.csv is not None and Path(task.csv).exists():
        if row["status"] == "ok" and not task.keep_csv:
            Path(task.csv).unlink()
        else:
            row["csv"] = task.csv
    _count("runs")
    row["wall_time"] = time.perf_counter() - wall0
    if marker is not None:
        marker.unlink(missing_ok=True)
    return row
