"""The report's runs: comparison and robustness jobs, run in parallel processes, each reduced to its error metrics."""
from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import shutil
import time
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
    cpu: float = 0.0                   # CPU seconds of the run with its CSVs and figures (its group's first job)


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


def _identity(job: Job) -> tuple:
    """What a run's recording depends on: jobs with the same identity (a comparison's run is also the robustness
    table's nominal run and the coupling table's exchange-once run) are run once."""
    exchange = job.exchange if job.exchange and job.exchange[0] != 1 else None
    return (str(job.scenario), repr(sorted(job.overrides.items())), job.stop, exchange, job.compiled)


def _execute(args: tuple[list[Job], dict, tuple[float, float], dict]) -> list[Outcome]:
    """One run for jobs of the same identity: each job's metrics over its own window, its CSV (a copy of the one
    the engine wrote) and its figures."""
    jobs, errors, window, ranges = args
    c0 = time.process_time()
    first = jobs[0]
    written = next((j.csv for j in jobs if j.csv), None)
    df, error = None, ""
    try:
        if first.exchange and first.exchange[0] != 1:
            sc = load_scenario(first.scenario, overrides=dict(first.overrides), stop_time=first.stop,
                               compiled=first.compiled)
            df = run_scenario(finer_exchange(sc, *first.exchange), csv=written or False, progress=False)
        else:               # the worker's system of the scenario, reset: loading and building cost more than a run
            df = run_kept(first.scenario, first.overrides, first.stop, first.compiled, csv=written)
    except CosimError as exc:
        error = str(exc)
    _copy_csv(written, [j.csv for j in jobs])
    out = []
    for job in jobs:
        if df is None:
            out.append(Outcome(job.key, {k: (math.inf, math.inf) for k in errors}, None, error))
            continue
        w = job.window or window
        drawn = case_figures(*job.figures, df) if job.figures else []
        out.append(Outcome(job.key, _metrics(df, errors, w), df if job.keep else None,
                           invalid=invalidity(_extremes(df, ranges, w), ranges), figures=drawn))
    out[0].cpu = time.process_time() - c0
    return out


def _copy_csv(written: Path | None, targets: list[Path | None]) -> None:
    """The run's CSV (complete, or what a failed run wrote) under every job's name."""
    if written is None or not Path(written).exists():
        return
    for target in targets:
        if target is not None and target != written:
            shutil.copyfile(written, target)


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


class Runs:
    """The report's runs on local worker processes (forked, one run at a time), submitted in batches as their
    inputs become known: the runs that do not need the tuned parameters run while the tuning studies do, so that
    no core waits at a phase boundary. Within a batch, jobs with the same inputs run once (_identity), the
    costliest first (figures, long runs, fine exchange). With workers = 1 every run happens at submit, in
    this process. Results do not depend on the order: every run starts from its system's reset state."""

    def __init__(self, errors: dict, window: tuple[float, float], workers: int, ranges: dict | None = None,
                 compiled: bool | None = None) -> None:
        self._args = (errors, window, ranges or {})
        self._compiled = compiled
        self._pool = ProcessPoolExecutor(max_workers=workers, initializer=_run_worker) if workers > 1 else None
        self._futures: list[Any] = []
        self._done: dict[tuple, Outcome] = {}

    def submit(self, jobs: list[Job]) -> None:
        """Start the jobs (`compiled`, the spec's compiled_components, for those that do not choose)."""
        groups: dict[tuple, list[Job]] = {}
        for j in jobs:
            if j.compiled is None and self._compiled is not None:
                j = dataclasses.replace(j, compiled=self._compiled)
            groups.setdefault(_identity(j), []).append(j)
        for group in sorted(groups.values(), key=_cost, reverse=True):
            if self._pool is None:
                self._keep(_execute((group, *self._args)))
            else:
                self._futures.append(self._pool.submit(_execute, (group, *self._args)))

    def results(self, jobs: list[Job]) -> dict[tuple, Outcome]:
        """The outcome of every job submitted, in the order of `jobs` (their keys)."""
        for f in self._futures:
            self._keep(f.result())
        self._futures = []
        return {j.key: self._done[j.key] for j in jobs}

    def _keep(self, outcomes: list[Outcome]) -> None:
        self._done.update((o.key, o) for o in outcomes)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Runs:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _run_worker() -> None:
    """Initializer of the report's run workers (forked): forget the systems the parent kept, and give the CPU
    to the tuning and judging sweeps first (nice +5): those are the report's critical path, one batch after
    another; the report's runs fill the cores their batches leave idle and take them over when they end."""
    forget_inherited()
    with contextlib.suppress(OSError, AttributeError):     # no nice on Windows
        os.nice(5)


def _cost(group: list[Job]) -> tuple[bool, float]:
    """For the order of submission: a run with figures takes 20 times one without, then the simulated time."""
    n = max(j.exchange[0] if j.exchange else 1 for j in group)
    return any(j.figures for j in group), max(j.stop for j in group) * n


def run_all(jobs: list[Job], errors: dict, window: tuple[float, float], workers: int,
             ranges: dict | None = None, compiled: bool | None = None) -> dict[tuple, Outcome]:
    """Every job's outcome; `compiled` (the spec's compiled_components) for the jobs that do not choose."""
    with Runs(errors, window, workers if len(jobs) > 1 else 1, ranges, compiled) as runs:
        runs.submit(jobs)
        return runs.results(jobs)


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
