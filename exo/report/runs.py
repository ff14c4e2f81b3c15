"""The report's runs: comparison and robustness jobs, run in parallel processes, each reduced to its error metrics."""
from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, CosimError
from cosim.formats.load import load_scenario
from cosim.master.simulation import run_scenario
from cosim.studies.metrics import peak_abs, rms
from cosim.studies.worker import forget_inherited, run_kept
from exo.report.figures import case_figures
from exo.report.spec import ReportSpec


@dataclass
class Job:
    key: tuple
    scenario: Path
    overrides: dict[str, Any]
    stop: float
    keep: bool = True                  # return the DataFrame
    window: tuple[float, float] | None = None   # this run's steady-state window (None: the report's)
    exchange: tuple[int, tuple[str, ...]] | None = None   # (n, fast components): those exchange n times per step
    compiled: bool | None = None       # the spec's compiled_components: that variant of every component
    csv: Path | None = None            # the run's CSV, written by the engine where the run runs
    figures: tuple | None = None       # (spec, comparison, case, controller, folder): its figures, drawn there too


@dataclass
class Outcome:
    key: tuple
    metrics: dict[str, tuple[float, float]] = field(default_factory=dict)   # error -> (max, rms)
    frame: Any = None
    error: str | None = None
    invalid: str = ""                  # why the run left the model's validity ([validity]), "" when it did not
    figures: list[str] = field(default_factory=list)   # the report's lines for the figures the run drew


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


def invalidity(extremes: dict[str, tuple[float, float]], ranges: dict[str, tuple[float, float]]) -> str:
    """What left its valid range: {signal: (min, max)} of a run against [validity] ranges {signal: (low, high)}."""
    out = []
    for sig, (lo, hi) in ranges.items():
        if sig not in extremes:
            continue
        mn, mx = extremes[sig]
        if not (mn >= lo):
            out.append(f"{sig} reached {mn:.4g} (below {lo:g})")
        if not (mx <= hi):
            out.append(f"{sig} reached {mx:.4g} (above {hi:g})")
    return "; ".join(out)


def _extremes(df, ranges: dict, window: tuple[float, float]) -> dict[str, tuple[float, float]]:
    t = df["time"].to_numpy()
    mask = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    return {s: (float(df[s].to_numpy()[mask].min()), float(df[s].to_numpy()[mask].max()))
            for s in ranges if s in df and mask.any()}


def _execute(args: tuple[Job, dict, tuple[float, float], dict]) -> Outcome:
    job, errors, window, ranges = args
    window = job.window or window
    try:
        if job.exchange:
            sc = load_scenario(job.scenario, overrides=dict(job.overrides), stop_time=job.stop, compiled=job.compiled)
            df = run_scenario(finer_exchange(sc, *job.exchange), csv=job.csv or False, progress=False)
        else:               # the worker's system of the scenario, reset: loading and building cost more than a run
            df = run_kept(job.scenario, job.overrides, job.stop, job.compiled, csv=job.csv)
    except CosimError as exc:
        return Outcome(job.key, {k: (math.inf, math.inf) for k in errors}, None, str(exc))
    m = _metrics(df, errors, window)
    drawn = case_figures(*job.figures, df) if job.figures else []
    return Outcome(job.key, m, df if job.keep else None, invalid=invalidity(_extremes(df, ranges, window), ranges),
                   figures=drawn)


def finer_exchange(sc: Any, n: int, fast: tuple[str, ...]) -> Any:
    """The scenario with the components `fast` (the plant pair) exchanging n times per step of the others: the
    master step divided by n, every other component's step_multiplier (and the output's `every`) times n, so the
    discrete-time controller, sensor and reference keep their sample period."""
    if n == 1:
        return sc
    unknown = [f for f in fast if f not in sc.components]
    if unknown:
        raise ConfigError(f"[coupling] plant: {unknown[0]!r} is not a component of the scenario")
    comps = {name: spec if name in fast else dataclasses.replace(spec, step_multiplier=spec.step_multiplier * n)
             for name, spec in sc.components.items()}
    return dataclasses.replace(sc, components=comps,
                               experiment=dataclasses.replace(sc.experiment, step=sc.experiment.step / n),
                               output=dataclasses.replace(sc.output, every=sc.output.every * n))


def run_all(jobs: list[Job], errors: dict, window: tuple[float, float], workers: int,
             ranges: dict | None = None, compiled: bool | None = None) -> dict[tuple, Outcome]:
    """Every job's outcome; `compiled` (the spec's compiled_components) for the jobs that do not choose."""
    args = [(j if j.compiled is not None or compiled is None else dataclasses.replace(j, compiled=compiled),
             errors, window, ranges or {}) for j in jobs]
    if workers <= 1 or len(jobs) <= 1:
        return {o.key: o for o in map(_execute, args)}
    with ProcessPoolExecutor(max_workers=workers, initializer=forget_inherited) as pool:
        return {o.key: o for o in pool.map(_execute, args)}   # one job at a time: a run with figures takes 20 times one without


def robustness_cases(rob: dict) -> list[str]:
    """The robustness table's cases and those of its variations (a variation's own ``cases`` replace the table's,
    e.g. friction variations only on the cases with friction), in order of appearance."""
    own = (c for v in rob.get("variations", []) for c in v.get("cases", []))
    return list(dict.fromkeys([*rob.get("cases", []), *own]))


def prebuild(S: ReportSpec) -> None:
    """Load (and so build) every scenario once in this process, so that workers find the built FMUs and the
    compiled components' machine code cached."""
    for case in S.cases:
        for ctrl in case["scenarios"]:
            sc = load_scenario(S.scenario(case, ctrl), compiled=S.compiled)
            for comp in sc.components.values():
                if comp.fmu is not None:
                    comp.resolve_fmu()


def scaled(scenario: Path, scale: dict[str, float], spec: Path) -> dict[str, float]:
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
