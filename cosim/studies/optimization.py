"""Optimisation over sweeps: a seeded scipy optimiser whose objective evaluations run as batches of sweep cases.

A study names a base scenario, the parameters to vary with their bounds (linear or log scale, whole numbers for
options), the metrics of each run (cosim.studies.metrics expressions over the recorded signals, over a window) and an
objective: an expression over those metric names in the same safe language, e.g.
``e_rms + 0.02 * maximum(0, u_tv - 40)``. The optimiser is scipy's differential evolution with a fixed seed and a
fixed budget: a population of ``population`` points (a Latin hypercube, plus an optional start point) and
generations until ``evaluations`` runs are spent. Each population is one sweep (cosim.studies.sweep, a ``cases`` design),
so it runs in this process, on local worker processes or on Dask, and with an output folder every run is in the
sweep's journal: the same study run again replays the same points (the optimiser is deterministic given the
values) and takes them from the journal, so an interrupted study resumes where it stopped.

    study = Study("scenarios/paper_smc_2hz.toml",
                  variables=[Variable("controller.c", 500.0, 2e4, log=True),
                             Variable("controller.use_acceleration", 0.0, 1.0, integer=True)],
                  metrics={"e_rms": "rms(controller.e)"}, objective="e_rms", window=(1.0, 3.0),
                  evaluations=60, population=12, seed=1)
    result = optimize(study, workers=2)
    result.best, result.value, result.history
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.core.errors import ConfigError, did_you_mean
from cosim.studies.metrics import Metric, compile_metric

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Variable", "Variant", "Study", "StudyResult", "optimize", "variables_from_table", "FAILED"]

FAILED = 1e30          # what the optimiser sees for a failed run or a non-finite objective
VARIABLE_KEYS = ("low", "high", "scale", "integer")


@dataclass(frozen=True)
class Variable:
    """One varied parameter: bounds [low, high]; ``log`` searches log10 of it; ``integer`` whole numbers only
    (an on/off option is ``Variable(name, 0.0, 1.0, integer=True)``; int bounds give int values)."""

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ConfigError(f"{self.name}: needs low < high, not low = {self.low!r}, high = {self.high!r}")
        if self.log and (self.low <= 0 or self.integer):
            raise ConfigError(f"{self.name}: a log-scale variable needs low > 0 and is not an integer")

    @property
    def bounds(self) -> tuple[float, float]:
        """The bounds in the optimiser's coordinate."""
        return (math.log10(self.low), math.log10(self.high)) if self.log else (float(self.low), float(self.high))

    def coordinate(self, value: float) -> float:
        """The optimiser's coordinate of a value (clipped to the bounds first: 0 for a log variable is its low)."""
        value = min(max(float(value), self.low), self.high)
        return math.log10(value) if self.log else value

    def value(self, x: float) -> Any:
        """The parameter value of the optimiser's coordinate x (clipped to the bounds, rounded for integers)."""
        lo, hi = self.bounds
        x = min(max(float(x), lo), hi)
        if self.integer:
            whole = round(x)
            return int(whole) if isinstance(self.low, int) and isinstance(self.high, int) else float(whole)
        return 10.0 ** x if self.log else x


def variables_from_table(table: Mapping[str, Any], where: str) -> list[Variable]:
    """``{"controller.c" = { low = 500.0, high = 2e4, scale = "log" }, ...}`` (TOML) -> variables, in order."""
    out = []
    for name, spec in table.items():
        w = f"{where} {name!r}"
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{w} must be a table like {{ low = 1.0, high = 10.0, scale = \"log\" }}")
        for key in spec:
            if key not in VARIABLE_KEYS:
                raise ConfigError(f"{w}: unknown key {key!r}{did_you_mean(key, VARIABLE_KEYS)}")
        if "low" not in spec or "high" not in spec:
            raise ConfigError(f"{w} needs low and high")
        scale = spec.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise ConfigError(f"{w}: scale must be \"linear\" or \"log\", not {scale!r}")
        for key in ("low", "high"):
            if isinstance(spec[key], bool) or not isinstance(spec[key], (int, float)):
                raise ConfigError(f"{w}: {key} must be a number, not {spec[key]!r}")
        try:
            out.append(Variable(name, spec["low"], spec["high"], log=scale == "log",
                                integer=bool(spec.get("integer", False))))
        except ConfigError as exc:
            raise ConfigError(f"{where} {exc}") from None
    if not out:
        raise ConfigError(f"{where}: no variables to optimise")
    return out


@dataclass(frozen=True)
class Variant:
    """One case of a robust study (``Study.variants``): its own scenario, fixed parameters, replicates, metric
    expressions (the same names as the study's; None: the study's) and factors on the point's values
    (``point_scale``, e.g. {"controller.c": 1.1}: the point must also work with a 10 % larger c)."""

    label: str
    scenario: str | Path
    fixed: Mapping[str, Any] = field(default_factory=dict)
    replicates: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    metrics: Mapping[str, Any] | None = None
    point_scale: Mapping[str, float] = field(default_factory=dict)


@dataclass
class Study:
    """A scenario, the variables with bounds, the run metrics, the objective over them and the budget.

    The budget is spent in whole populations: the initial one, then evaluations // population - 1 generations.
    With ``replicates`` (one parameter and its values, e.g. noise seeds), every point runs once per value and
    its metrics are the means over them (common random numbers: every point sees the same seeds); an evaluation
    then costs that many runs.

    With ``variants`` (a robust study), every point runs on each variant instead of the study's own scenario, and
    its objective is the worst (``combine = "max"``) or the mean (``"mean"``) of the variants' objectives; the
    history keeps each variant's objective (``objective[label]``) and the metrics of the worst variant.
    """

    scenario: str | Path
    variables: Sequence[Variable]
    metrics: Mapping[str, Any]
    objective: str
    window: tuple[float | None, float | None] | None = None
    stop_time: float | None = None
    fixed: Mapping[str, Any] = field(default_factory=dict)
    evaluations: int = 100
    population: int = 10
    seed: int = 0
    start: Mapping[str, Any] | None = None     # a point put first in the initial population
    replicates: Mapping[str, Sequence[Any]] = field(default_factory=dict)   # e.g. {"sensor.seed": [1, 2, 3]}
    where: str = "study"
    variants: Sequence[Variant] = ()
    combine: str = "max"
    compiled: bool | None = None     # True / False: that variant of every Python component (cosim.formats.variants)

    def __post_init__(self) -> None:
        w = self.where
        self.variables = list(self.variables)
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ConfigError(f"{w}: a variable is given twice in {names}")
        for key, value, least in (("population", self.population, 5), ("evaluations", self.evaluations, 1)):
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise ConfigError(f"{w}: {key} must be a whole number >= {least}, not {value!r}")
        for r in [self.replicates] + [v.replicates for v in self.variants]:
            if len(r) > 1 or any(not list(v) for v in r.values()):
                raise ConfigError(f"{w}: replicates takes one parameter with a non-empty list of values")
        if self.combine not in ("max", "mean"):
            raise ConfigError(f"{w}: combine must be 'max' or 'mean', not {self.combine!r}")
        labels = [v.label for v in self.variants]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"{w}: variant labels must differ: {labels}")
        for v in self.variants:
            if v.metrics is not None and set(v.metrics) != set(self.metrics):
                raise ConfigError(f"{w}: variant {v.label!r} must define the metrics {sorted(self.metrics)}")
            unknown = [k for k in v.point_scale if k not in names]
            if unknown:
                raise ConfigError(f"{w}: variant {v.label!r} point_scale: {unknown[0]!r} is not a variable"
                                  f"{did_you_mean(unknown[0], names)}")
        if self.evaluations < self.population:
            raise ConfigError(f"{w}: evaluations ({self.evaluations}) must be at least one population "
                              f"({self.population})")
        self._objective = compile_metric(Metric("objective", self.objective), f"{w}: objective")
        unknown = [c for c in self._objective.columns if c not in self.metrics]
        if unknown:
            raise ConfigError(f"{w}: objective {self.objective!r}: no metric {unknown[0]!r}"
                              f"{did_you_mean(unknown[0], list(self.metrics))}")

    @property
    def generations(self) -> int:
        """Generations after the initial population that the budget pays for."""
        return self.evaluations // self.population - 1

    def objective_value(self, metrics: Mapping[str, float]) -> float:
        """The objective of one run's metrics (nan when a metric is missing or the value is not finite)."""
        if any(m not in metrics for m in self._objective.columns):
            return math.nan
        value = self._objective.evaluate({**metrics, "time": 0.0}, np.zeros(1))
        return value if math.isfinite(value) else math.nan

    def initial_population(self) -> np.ndarray:
        """A seeded Latin hypercube over the bounds (optimiser coordinates), the start point first if given."""
        from scipy.stats import qmc

        lo, hi = np.array([v.bounds for v in self.variables]).T
        pop = qmc.scale(qmc.LatinHypercube(d=len(self.variables), seed=self.seed).random(self.population), lo, hi)
        if self.start:
            missing = [v.name for v in self.variables if v.name not in self.start]
            if missing:
                raise ConfigError(f"{self.where}: start point lacks {', '.join(missing)}")
            pop[0] = [v.coordinate(self.start[v.name]) for v in self.variables]
        for j, v in enumerate(self.variables):
            if v.integer:
                pop[:, j] = np.round(pop[:, j])
        return pop

    def point(self, x: Sequence[float]) -> dict[str, Any]:
        return {v.name: v.value(xi) for v, xi in zip(self.variables, x)}

    def cases(self) -> list[Variant]:
        """The variants every point runs on (the study's own scenario when it has none)."""
        return list(self.variants) or [Variant("", self.scenario, self.fixed, self.replicates)]


@dataclass
class StudyResult:
    """The best point, its objective and metrics, and every evaluation in order (the ``history`` frame:
    evaluation, batch, the parameters, the metrics, objective, best (so far), status, error)."""

    best: dict[str, Any]
    value: float
    metrics: dict[str, float]
    history: pd.DataFrame
    study: Study

    def convergence(self) -> tuple[np.ndarray, np.ndarray]:
        """(evaluations 1..n, best objective so far)."""
        h = self.history
        return h["evaluation"].to_numpy(), h["best"].to_numpy()


def optimize(study: Study, out_dir: str | Path | None = None, workers: int = 1, scheduler: Any = None,
             progress: bool = False) -> StudyResult:
    """Minimise the study's objective with differential evolution (seeded, fixed budget, no polishing).

    Every population is one sweep of ``cases``; ``out_dir`` holds that sweep's journal (resume) and, at the
    end, ``history.csv``. workers/scheduler as for cosim.studies.sweep.run_sweep.
    """
    import pandas as pd
    from scipy.optimize import differential_evolution

    folder = Path(out_dir) if out_dir is not None else None
    names = [v.name for v in study.variables]
    rows: list[dict[str, Any]] = []
    best = [math.inf]

    def evaluate(x: np.ndarray) -> np.ndarray:
        points = [study.point(col) for col in np.atleast_2d(x.T)]
        values = _generation(study, points, rows, best, folder, workers, scheduler)
        if progress:
            import sys
            print(f"{study.where}: {len(rows)} of {study.evaluations} evaluations, best {best[0]:.6g}",
                  file=sys.stderr)
        return values

    bounds = [v.bounds for v in study.variables]
    integrality = [v.integer for v in study.variables]
    init = study.initial_population()
    if study.generations > 0:
        differential_evolution(evaluate, bounds, init=init, maxiter=study.generations, seed=study.seed,
                               polish=False, tol=0.0, atol=0.0, vectorized=True, updating="deferred",
                               integrality=integrality if any(integrality) else None)
    else:
        evaluate(init.T)
    per = [f"objective[{v.label}]" for v in study.variants]
    history = pd.DataFrame(rows, columns=["evaluation", "batch", *names, *study.metrics, *per, "objective", "best",
                                          "status", "error"])
    if folder is not None:
        history.to_csv(folder / "history.csv", index=False)
    ok = history[np.isfinite(history["objective"].to_numpy(dtype=float))]
    if ok.empty:
        first = history["error"].iloc[0] if len(history) else "no evaluation"
        raise ConfigError(f"{study.where}: every evaluation failed (first: {first})")
    top = ok.loc[ok["objective"].astype(float).idxmin()]
    return StudyResult(best={n: _plain(top[n]) for n in names}, value=float(top["objective"]),
                       metrics={m: float(top[m]) for m in study.metrics}, history=history, study=study)


def _generation(study: Study, points: list[dict[str, Any]], rows: list[dict[str, Any]], best: list[float],
                folder: Path | None, workers: int, scheduler: Any) -> np.ndarray:
    """Evaluate one population as one sweep (replicates x points); append a history row per point (updating
    best[0]); return the objective values (FAILED for a point whose runs did not all succeed)."""
    from cosim.studies.sweep import Sweep, run_sweep

    batch = rows[-1]["batch"] + 1 if rows else 0
    cases = study.cases()
    per_case = []                       # per variant: per point, (metrics or None, objective, error)
    for v in cases:
        scaled = [{k: x * v.point_scale.get(k, 1.0) for k, x in p.items()} for p in points]
        sweep = Sweep(v.scenario, grid=v.replicates, cases=scaled, fixed=v.fixed,
                      metrics=study.metrics if v.metrics is None else v.metrics, window=study.window,
                      stop_time=study.stop_time, compiled=study.compiled,
                      where=f"{study.where}{' ' + v.label if v.label else ''} (batch {batch})")
        sub = folder / v.label if folder is not None and v.label else folder
        summary = run_sweep(sweep, out_dir=sub, workers=workers, scheduler=scheduler)
        per_case.append(_per_point(study, summary, len(points)))
    values = np.full(len(points), FAILED)
    for i, point in enumerate(points):
        results = [pc[i] for pc in per_case]
        objectives = [r[1] for r in results]
        ok = all(r[0] is not None for r in results)
        finite = ok and all(math.isfinite(o) for o in objectives)
        worst = max(range(len(results)), key=lambda k: objectives[k]) if finite else 0
        value = (max(objectives) if study.combine == "max" else float(np.mean(objectives))) if finite else math.nan
        metrics = results[worst][0] or {}
        if finite:
            values[i] = value
            best[0] = min(best[0], value)
        rows.append({"evaluation": len(rows) + 1, "batch": batch, **point,
                     **{m: metrics.get(m, math.nan) for m in study.metrics},
                     **{f"objective[{v.label}]": o for v, o in zip(study.variants, objectives)},
                     "objective": value, "best": best[0], "status": "ok" if ok else "failed",
                     "error": next((r[2] for r in results if r[2]), "")})
    return values


def _per_point(study: Study, summary: Any, n: int) -> list[tuple[dict[str, float] | None, float, str]]:
    """Per point of a sweep over n points (the design is replicates, slowest, x points): its metrics (the mean
    over its replicates, NaN left out as pandas' mean does) or None when a run failed, its objective and the
    first failed run's error. On numpy columns: slicing the frame per point cost the master 2 ms a point."""
    ok = np.array([s == "ok" for s in summary["status"].tolist()], dtype=bool)
    errors = summary["error"].tolist()
    columns = {m: summary[m].to_numpy(dtype=float) for m in study.metrics}
    out = []
    for i in range(n):
        if not ok[i::n].all():
            first = next(k for k in range(i, len(ok), n) if not ok[k])
            out.append((None, math.nan, errors[first]))
            continue
        metrics = {}
        for m, col in columns.items():
            v = col[i::n]
            keep = ~np.isnan(v)
            count = int(keep.sum())
            metrics[m] = float(np.where(keep, v, 0.0).sum() / count) if count else math.nan
        out.append((metrics, study.objective_value(metrics), ""))
    return out


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value
