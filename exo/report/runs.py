"""The report's runs: comparison and robustness jobs, run in parallel processes, each reduced to its error metrics."""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, CosimError
from cosim.formats.load import load_scenario
from cosim.master.simulation import run_scenario
from cosim.studies.metrics import peak_abs, rms
from exo.report.spec import _Spec


@dataclass
class Job:
    key: tuple
    scenario: Path
    overrides: dict[str, Any]
    stop: float
    keep: bool = True                  # return the DataFrame


@dataclass
class Outcome:
    key: tuple
    metrics: dict[str, tuple[float, float]] = field(default_factory=dict)   # error -> (max, rms)
    frame: Any = None
    error: str | None = None


def _metrics(df, errors: dict[str, dict], window: tuple[float, float]) -> dict[str, tuple[float, float]]:
    t = df["time"].to_numpy()
    mask = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    out = {}
    for key, err in errors.items():
        if err["signal"] not in df or err["minus"] not in df:
            continue
        e = (df[err["signal"]].to_numpy() - df[err["minus"]].to_numpy())[mask]
        out[key] = (peak_abs(e), rms(e)) if e.size else (math.nan, math.nan)
    return out


def _execute(args: tuple[Job, dict, tuple[float, float]]) -> Outcome:
    job, errors, window = args
    try:
        sc = load_scenario(job.scenario, overrides=dict(job.overrides), stop_time=job.stop)
        df = run_scenario(sc, csv=False, progress=False)
    except CosimError as exc:
        return Outcome(job.key, {k: (math.inf, math.inf) for k in errors}, None, str(exc))
    m = _metrics(df, errors, window)
    return Outcome(job.key, m, df if job.keep else None)


def _run_all(jobs: list[Job], errors: dict, window: tuple[float, float], workers: int) -> dict[tuple, Outcome]:
    args = [(j, errors, window) for j in jobs]
    if workers <= 1 or len(jobs) <= 1:
        return {o.key: o for o in map(_execute, args)}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return {o.key: o for o in pool.map(_execute, args, chunksize=max(1, len(args) // (8 * workers)))}


def _robustness_cases(rob: dict) -> list[str]:
    """The robustness table's cases and those of its variations (a variation's own ``cases`` replace the table's,
    e.g. friction variations only on the cases with friction), in order of appearance."""
    own = (c for v in rob.get("variations", []) for c in v.get("cases", []))
    return list(dict.fromkeys([*rob.get("cases", []), *own]))


def _prebuild(S: _Spec) -> None:
    """Load (and so build) every scenario once in this process, so that workers find the built FMUs cached."""
    for case in S.cases:
        for ctrl in case["scenarios"]:
            sc = load_scenario(S.scenario(case, ctrl))
            for comp in sc.components.values():
                if comp.fmu is not None:
                    comp.resolve_fmu()


def _scaled(scenario: Path, scale: dict[str, float], spec: Path) -> dict[str, float]:
    """{"comp.var": factor} -> {"comp.var": factor * value the scenario gives}."""
    if not scale:
        return {}
    sc = load_scenario(scenario)
    out = {}
    for key, factor in scale.items():
        comp, _, var = key.partition(".")
        spec_c = sc.components.get(comp)
        if spec_c is None or var not in spec_c.parameters:
            raise ConfigError(f"{spec}: [robustness] scale {key!r}: {scenario.name} does not give {key} a value "
                              "(set it in the component config so that it can be scaled)")
        out[key] = float(spec_c.parameters[var]) * float(factor)
    return out
