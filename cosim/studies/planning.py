"""Planning a sweep: its runs checked against the scenario (parameter names, metric columns and windows) before
anything runs, each with its run id (resume) and fingerprint (staleness)."""
from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from cosim.studies import worker as sweep_worker
from cosim.studies.design import Sweep
from cosim.studies.fingerprint import run_fingerprint, resolved_text
from cosim.studies.metrics import Metric, compile_metric
from cosim.studies.worker import RunTask


@dataclass
class Plan:
    """The checked runs of a sweep: one task per case, the varied parameters and the metric names."""

    tasks: list[RunTask]
    parameters: list[str]
    metrics: list[str]


_CHECKED: dict[tuple, Any] = {}


def _checking_system(path: Path, scenario: Any, stop_time: float | None, resolved: str) -> Any:
    """The scenario's system built (never instantiated) for the name checks, kept per file version and resolved
    scenario: building validates every FMU, which costs more than a batch of short runs."""
    key = (str(path), (path.stat().st_mtime_ns, resolved), stop_time)
    system = _CHECKED.get(key)
    if system is None:
        for old in [k for k in _CHECKED if k[0] == key[0]]:
            for comp in _CHECKED.pop(old).components:
                comp.free()
            sweep_worker.reload_components(scenario)
        system = _CHECKED[key] = scenario.build()
    return system


def clear_cache() -> None:
    """Free every system this process keeps for sweeps: the reused instances of this thread's runs and the
    systems built for checking sweep files."""
    sweep_worker.clear_cache()
    for system in _CHECKED.values():
        for comp in system.components:
            comp.free()
    _CHECKED.clear()


def _check_against_scenario(sweep: Sweep, scenario: Any, system: Any, csv: bool) -> tuple[str, ...] | None:
    """Check parameter names and metric columns on a built (not instantiated) system; the record list."""
    w = sweep.where
    for key in [*sweep.parameter_names, *sweep.fixed]:
        comp_name, _, var = key.partition(".")
        if comp_name not in scenario.components:
            raise ConfigError(f"{w}: parameter {key!r}: the scenario {str(sweep.scenario)!r} has no component "
                              f"{comp_name!r}{did_you_mean(comp_name, scenario.components)}")
        comp = system.component(comp_name)
        if var not in comp.variables:
            raise ConfigError(f"{w}: parameter {key!r}: component {comp_name!r} has no variable {var!r}"
                              f"{did_you_mean(var, comp.variables)}")
        v = comp.variables[var]
        if not v.settable("instantiated"):
            raise ConfigError(f"{w}: parameter {key!r} is a {v.causality} and cannot be set")
    columns: list[str] = []
    signals = [f"{n}.{v}" for n, member in system.members.items() for v in member.component.variables]
    for m in sweep.metrics:
        for c in compile_metric(m).columns:
            if c == "time" or c in columns:
                continue
            if c not in signals:
                raise ConfigError(f"{w}: [metrics] {m.name}: no recorded signal {c!r}{did_you_mean(c, signals)}")
            columns.append(c)
    if csv:
        base = list(scenario.output.variables) if scenario.output.variables else [
            f"{c}.{v}" for c, v in system.all_outputs()]
        record = base + [c for c in columns if c not in base]
    else:
        record = columns
    recorded = ["time"] + [f"{c}.{v}" for c, v in system.expand(record, f"{w}: [metrics]: ")] if record else [
        "time"] + [f"{c}.{v}" for c, v in system.all_outputs()]
    for m in sweep.metrics:
        compile_metric(m, f"{w}: [metrics] {m.name}").check_columns(recorded)
        lo, hi = m.window
        exp = scenario.experiment
        for t in (lo, hi):
            if t is not None and not exp.start - 1e-12 <= t <= exp.stop + 1e-12:
                raise ConfigError(f"{w}: [metrics] {m.name}: window time {t!r} s is outside the run "
                                  f"[{exp.start:g}, {exp.stop:g}] s")
    return tuple(record) if record else None


def _run_id(scenario_bytes: bytes, stop_time: float | None, params: Mapping[str, Any],
            metrics: Sequence[Metric]) -> str:
    text = json.dumps({"stop_time": stop_time, "parameters": sorted(params.items()),
                       "metrics": [(m.name, m.expr, list(m.window)) for m in metrics]}, sort_keys=True)
    return hashlib.sha256(scenario_bytes + b"\0" + text.encode()).hexdigest()[:16]


def plan(sweep: Sweep, out_dir: Path | None = None) -> Plan:
    """The sweep's runs, checked against its scenario before anything runs."""
    from cosim.formats.load import load_scenario

    path = sweep.scenario_path()
    if not path.exists():
        raise ConfigError(f"{sweep.where}: scenario {str(sweep.scenario)!r} not found")
    scenario = load_scenario(path, stop_time=sweep.stop_time)
    resolved = resolved_text(scenario, sweep.folder)
    system = _checking_system(path, scenario, sweep.stop_time, resolved)
    record = _check_against_scenario(sweep, scenario, system, csv=sweep.per_run_csv != "none")
    base = run_fingerprint(scenario, resolved, system)
    data = path.read_bytes()
    tasks = []
    for i, case in enumerate(sweep.design()):
        params = {**sweep.fixed, **case}
        run_id = _run_id(data, sweep.stop_time, params, sweep.metrics)
        fingerprint = hashlib.sha256(f"{base}\0{run_id}".encode()).hexdigest()[:16]
        csv = None
        if sweep.per_run_csv != "none" and out_dir is not None:
            csv = str((out_dir / "runs" / f"{i:05d}-{run_id[:8]}.csv").resolve())
        tasks.append(RunTask(case=i, run_id=run_id, scenario=str(path), stop_time=sweep.stop_time,
                             parameters=params, record=record, metrics=tuple(sweep.metrics), csv=csv,
                             keep_csv=sweep.per_run_csv == "all", reuse=sweep.reuse, timeout=sweep.timeout,
                             fingerprint=fingerprint, system_key=base[:16]))
    return Plan(tasks, sweep.parameter_names, [m.name for m in sweep.metrics])
