"""Parameter sweeps and Monte Carlo studies over a scenario: design, parallel runs, metrics, resumable summary.

A sweep names a base scenario and a design: a full grid, explicit cases and random samples (the design is
the Cartesian product of the blocks given, so a grid of gains times 20 random noise seeds is one sweep),
plus fixed parameters and metrics computed per run. Runs go to the calling process (``workers=1``), a pool
of local processes (``workers=N``) or a Dask cluster (``scheduler="tcp://..."``); each process loads its
own FMUs and reuses them from run to run (cosim.studies.worker).

With an output folder every finished run is appended to ``runs.jsonl`` at once, and ``summary.csv``
(optionally ``summary.parquet``) holds one row per case, sorted by case. Running the same sweep again
skips every case whose run id (a hash of the scenario file, the case's parameters and the metrics) is
already there, so an interrupted sweep resumes where it stopped. Each run also carries a fingerprint (a hash of
the resolved scenario, the FMU files, the Python component sources and the package version): a finished run
whose fingerprint no longer matches is stale and runs again (``keep_stale`` keeps it). The journal is append-only
with an fsync per record and the summary is replaced atomically, so a machine that dies mid-sweep loses nothing.

Sweep file (TOML), paths relative to it::

    scenario = "paper_smc_2hz.toml"
    stop_time = 2.0                      # optional: shorter runs than the scenario's
    output = "../results/sweep_smc_gains"
    per_run_csv = "none"                 # "none", "all" or "failed"
    timeout = 60.0                       # optional: wall-clock limit of each run, s

    [grid]
    "controller.c" = [1000.0, 2000.0, 4000.0]
    "controller.K" = { geomspace = [1e6, 1e7, 3] }

    [random]
    samples = 10
    seed = 1
    [random.parameters]
    "sensor.seed" = { distribution = "integers", low = 0, high = 1000000 }

    [fixed]
    "sensor.noise_std" = 3.0

    [metrics]
    window = [1.0, 2.0]
    e_max = "max(abs(controller.e))"
    e_rms = { expr = "rms(col('sensor.F_L_sample') - col('reference.F_d'))", window = [1.5, 2.0] }
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import signal
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes

from cosim.core.errors import ConfigError, CosimError, did_you_mean
from cosim.studies.metrics import Metric, compile_metric
from cosim.studies import worker as sweep_worker
from cosim.studies.worker import RunTask, run_case, worker_stats

__all__ = ["Sweep", "Distribution", "Metric", "Plan", "load_sweep", "plan", "run_sweep", "plot_sweep", "uniform",
           "normal", "log_uniform", "integers", "choice", "clear_cache", "worker_stats", "shutdown_workers",
           "summary_columns_for_comparison", "WorkerStartError"]

SWEEP_KEYS = ("scenario", "title", "description", "stop_time", "output", "per_run_csv", "parquet", "reuse",
              "timeout", "grid", "cases", "random", "fixed", "metrics")
RANDOM_KEYS = ("samples", "seed", "parameters")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "log-uniform": ("low", "high"),
                 "integers": ("low", "high"), "choice": ("values",)}
GRID_SPECS = ("linspace", "geomspace")
PER_RUN_CSV = ("none", "all", "failed")
MAX_RUNS = 1_000_000     # runs of one sweep: more is a typo (a count with too many zeros), refused before planning
RESERVED = ("case", "run_id", "status", "error", "wall_time", "worker", "csv", "fingerprint")


# distributions -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Distribution:
    """A random parameter: uniform(low, high), normal(mean, std), log-uniform(low, high),
    integers(low, high) with high excluded, or choice(values)."""

    kind: str
    args: tuple[Any, ...]

    def sample(self, rng: np.random.Generator, n: int) -> list[Any]:
        a = self.args
        if self.kind == "uniform":
            values = rng.uniform(a[0], a[1], n)
        elif self.kind == "normal":
            values = rng.normal(a[0], a[1], n)
        elif self.kind == "log-uniform":
            values = np.exp(rng.uniform(math.log(a[0]), math.log(a[1]), n))
        elif self.kind == "integers":
            return [int(v) for v in rng.integers(a[0], a[1], n)]
        else:
            return [_plain(a[0][i]) for i in rng.integers(0, len(a[0]), n)]
        return [float(v) for v in values]


def uniform(low: float, high: float) -> Distribution:
    return Distribution("uniform", (float(low), float(high)))


def normal(mean: float, std: float) -> Distribution:
    return Distribution("normal", (float(mean), float(std)))


def log_uniform(low: float, high: float) -> Distribution:
    return Distribution("log-uniform", (float(low), float(high)))


def integers(low: int, high: int) -> Distribution:
    """Whole numbers in [low, high): noise seeds for a Monte Carlo study."""
    return Distribution("integers", (int(low), int(high)))


def choice(values: Sequence[Any]) -> Distribution:
    return Distribution("choice", (tuple(values),))


def _plain(value: Any) -> Any:
    """numpy scalars -> Python numbers, so values hash, print and serialise the same everywhere."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _distribution(spec: Any, where: str) -> Distribution:
    if isinstance(spec, Distribution):
        dist = spec
    else:
        if not isinstance(spec, Mapping) or "distribution" not in spec:
            raise ConfigError(f"{where} must be a table like {{ distribution = \"uniform\", low = 0.0, high = 1.0 }}")
        kind = spec["distribution"]
        if kind not in DISTRIBUTIONS:
            raise ConfigError(f"{where}: unknown distribution {kind!r}{did_you_mean(str(kind), DISTRIBUTIONS)}")
        names = DISTRIBUTIONS[kind]
        for key in spec:
            if key != "distribution" and key not in names:
                raise ConfigError(f"{where}: unknown key {key!r} for a {kind} distribution"
                                  f"{did_you_mean(key, names)} (it takes {', '.join(names)})")
        missing = [n for n in names if n not in spec]
        if missing:
            raise ConfigError(f"{where}: a {kind} distribution needs {', '.join(missing)}")
        dist = Distribution(kind, tuple(spec[n] for n in names))
    a = dist.args
    if dist.kind == "choice":
        if not isinstance(a[0], (list, tuple)) or not a[0]:
            raise ConfigError(f"{where}: choice needs a non-empty list of values")
        return dist
    if not all(_is_number(x) and math.isfinite(x) for x in a):
        raise ConfigError(f"{where}: {dist.kind} takes finite numbers, not {list(a)!r}")
    if dist.kind == "normal" and a[1] < 0:
        raise ConfigError(f"{where}: normal std must be >= 0, not {a[1]!r}")
    if dist.kind in ("uniform", "log-uniform", "integers") and not a[0] < a[1]:
        raise ConfigError(f"{where}: {dist.kind} needs low < high, not low = {a[0]!r}, high = {a[1]!r}")
    if dist.kind == "log-uniform" and a[0] <= 0:
        raise ConfigError(f"{where}: log-uniform needs low > 0, not {a[0]!r}")
    if dist.kind == "integers" and not all(isinstance(x, int) for x in a):
        raise ConfigError(f"{where}: integers takes whole numbers low and high, not {list(a)!r}")
    return dist


def _grid_values(spec: Any, where: str) -> list[Any]:
    if isinstance(spec, Mapping):
        keys = [k for k in spec]
        if len(keys) != 1 or keys[0] not in GRID_SPECS:
            raise ConfigError(f"{where} must be a list of values or {{ linspace = [first, last, count] }} / "
                              f"{{ geomspace = [first, last, count] }}"
                              + (did_you_mean(keys[0], GRID_SPECS) if len(keys) == 1 else ""))
        args = spec[keys[0]]
        if (not isinstance(args, (list, tuple)) or len(args) != 3 or not all(_is_number(x) for x in args)
                or not isinstance(args[2], int) or not 1 <= args[2] <= MAX_RUNS):
            raise ConfigError(f"{where}: {keys[0]} takes [first, last, count] with a whole count from 1 to "
                              f"{MAX_RUNS}, not {args!r}")
        if not all(math.isfinite(x) for x in args[:2]):
            raise ConfigError(f"{where}: {keys[0]} takes finite first and last values, not {args!r}")
        if keys[0] == "geomspace" and (args[0] <= 0 or args[1] <= 0):
            raise ConfigError(f"{where}: geomspace needs positive first and last values, not {args!r}")
        fn = np.linspace if keys[0] == "linspace" else np.geomspace
        return [float(v) for v in fn(args[0], args[1], args[2])]
    if not isinstance(spec, (list, tuple)) or not spec:
        raise ConfigError(f"{where} must be a non-empty list of values, not {spec!r}")
    for v in spec:
        if not isinstance(v, (int, float, bool, str)):
            raise ConfigError(f"{where}: {v!r} is not a number, boolean or string")
    return [_plain(v) for v in spec]


def _flatten(table: Mapping[str, Any], leaf: Any = None, prefix: str = "") -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1} (unquoted dotted TOML keys); with `leaf`, a table stays whole once its key
    names a 'component.variable' or `leaf` accepts it (a grid spec or distribution table)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and not (leaf is not None and ("." in key or leaf(v))):
            out.update(_flatten(v, leaf, key + "."))
        else:
            out[key] = v
    return out


def _timeout(value: Any, where: str) -> float | None:
    if value is not None and not (_is_number(value) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{where} must be a positive number of seconds (wall clock per run), not {value!r}")
    return None if value is None else float(value)


def _window(value: Any, where: str) -> tuple[float | None, float | None]:
    if value is None:
        return (None, None)
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(v is None or _is_number(v) for v in value)):
        raise ConfigError(f"{where} must be [t_start, t_end] in seconds, not {value!r}")
    lo, hi = (None if v is None else float(v) for v in value)
    if lo is not None and hi is not None and not lo < hi:
        raise ConfigError(f"{where}: t_start {lo!r} must be before t_end {hi!r}")
    return (lo, hi)


# the sweep ------------------------------------------------------------------------------------------------
@dataclass
class Sweep:
    """A base scenario, a design and the metrics of each run.

    Build one in code::

        Sweep("scenarios/paper_smc_2hz.toml", grid={"controller.c": [1e3, 2e3, 4e3]},
              metrics={"e_rms": "rms(controller.e)"}, window=(1.0, 3.0))

    ``random`` maps parameters to distributions (``uniform(...)``, ``integers(...)``, ... or the TOML
    tables), drawn ``samples`` times from one generator seeded with ``seed``, in the order given.
    """

    scenario: str | Path
    grid: Mapping[str, Any] = field(default_factory=dict)
    cases: Sequence[Mapping[str, Any]] = ()
    random: Mapping[str, Any] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    fixed: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Any] | Sequence[Metric] = field(default_factory=dict)
    window: tuple[float | None, float | None] | None = None
    stop_time: float | None = None
    output: str | Path | None = None
    per_run_csv: str = "none"
    parquet: bool = False
    reuse: bool = True
    title: str = ""
    where: str = "sweep"
    timeout: float | None = None     # wall-clock limit of each run, s

    def __post_init__(self) -> None:
        w = self.where
        self.scenario = Path(self.scenario)
        if self.output is not None:
            self.output = Path(self.output)
        self.grid = {k: _grid_values(v, f"{w}: [grid] {k}") for k, v in self.grid.items()}
        cases = []
        for i, case in enumerate(self.cases):
            if not isinstance(case, Mapping):
                raise ConfigError(f"{w}: cases[{i}] must be a table of parameter values, not {case!r}")
            cases.append({k: _plain(v) for k, v in _flatten(case).items()})
        self.cases = cases
        self.random = {k: _distribution(v, f"{w}: [random.parameters] {k}") for k, v in self.random.items()}
        for key, value, what in (("samples", self.samples, "a whole number >= 0"),
                                 ("seed", self.seed, "a whole number")):
            if not isinstance(value, int) or isinstance(value, bool) or (key == "samples" and value < 0):
                raise ConfigError(f"{w}: [random] {key} must be {what}, not {value!r}")
        if self.random and self.samples < 1:
            raise ConfigError(f"{w}: [random] has parameters but samples = {self.samples}; give samples >= 1")
        runs = math.prod(len(v) for v in self.grid.values()) * max(1, len(self.cases)) * (
            self.samples if self.random else 1)
        if runs > MAX_RUNS:
            raise ConfigError(f"{w}: the design has {runs} runs; a sweep takes at most {MAX_RUNS} (split it into "
                              "several sweeps)")
        self.fixed = {k: _plain(v) for k, v in _flatten(self.fixed).items()}
        if self.per_run_csv not in PER_RUN_CSV:
            raise ConfigError(f"{w}: per_run_csv must be one of {', '.join(map(repr, PER_RUN_CSV))}, not "
                              f"{self.per_run_csv!r}{did_you_mean(str(self.per_run_csv), PER_RUN_CSV)}")
        if self.stop_time is not None and not _is_number(self.stop_time):
            raise ConfigError(f"{w}: stop_time must be a number of seconds, not {self.stop_time!r}")
        self.timeout = _timeout(self.timeout, f"{w}: timeout")
        default = _window(self.window, f"{w}: [metrics] window")
        self.metrics = self._metrics(self.metrics, default)
        self._check_keys()

    def _metrics(self, metrics: Any, default: tuple) -> list[Metric]:
        w = self.where
        out: list[Metric] = []
        items = metrics.items() if isinstance(metrics, Mapping) else [(m.name, m) for m in metrics]
        for name, spec in items:
            where = f"{w}: [metrics] {name}"
            if not isinstance(name, str) or not name.isidentifier():
                raise ConfigError(f"{where}: a metric name must be an identifier (letters, digits, _)")
            if name in RESERVED:
                raise ConfigError(f"{where}: {name!r} is a column of the summary; choose another name")
            if isinstance(spec, Metric):
                m = Metric(name, spec.expr, spec.window if spec.window != (None, None) else default)
            elif isinstance(spec, str):
                m = Metric(name, spec, default)
            elif isinstance(spec, Mapping):
                for key in spec:
                    if key not in ("expr", "window"):
                        raise ConfigError(f"{where}: unknown key {key!r}{did_you_mean(key, ('expr', 'window'))}")
                if not isinstance(spec.get("expr"), str):
                    raise ConfigError(f"{where}: needs expr = \"...\" (an expression over the recorded columns)")
                m = Metric(name, spec["expr"], _window(spec["window"], f"{where}: window")
                           if "window" in spec else default)
            else:
                raise ConfigError(f"{where} must be an expression string or {{ expr = \"...\", window = [a, b] }}")
            compile_metric(m, where)
            out.append(m)
        return out

    def _check_keys(self) -> None:
        w = self.where
        seen: dict[str, str] = {}
        blocks = [("[grid]", self.grid), ("[random.parameters]", self.random), ("[fixed]", self.fixed)]
        blocks += [(f"cases[{i}]", c) for i, c in enumerate(self.cases)]
        for block, keys in blocks:
            for key in keys:
                comp, dot, var = key.partition(".")
                if not dot or not comp or not var:
                    raise ConfigError(f"{w}: {block} {key!r} must name 'component.variable' (quote dotted keys: "
                                      f"\"controller.c\" = ...)")
                other = seen.get(key)
                if other is not None and not (other.startswith("cases[") and block.startswith("cases[")):
                    raise ConfigError(f"{w}: {block} {key!r} is also given in {other}; give each parameter once")
                seen.setdefault(key, block)
        for m in self.metrics:
            if m.name in seen:
                raise ConfigError(f"{w}: [metrics] {m.name!r} has the name of a parameter")

    # design -------------------------------------------------------------------------------------------
    @property
    def parameter_names(self) -> list[str]:
        """Every varied parameter, in design order (grid, cases, random)."""
        names = list(self.grid)
        for case in self.cases:
            names += [k for k in case if k not in names]
        return names + [k for k in self.random if k not in names]

    def design(self) -> list[dict[str, Any]]:
        """The cases in order: grid (first axis slowest) x explicit cases x random samples."""
        grid = [dict(zip(self.grid, values)) for values in itertools.product(*self.grid.values())] or [{}]
        cases = [dict(c) for c in self.cases] or [{}]
        randoms: list[dict[str, Any]] = [{}]
        if self.random:
            rng = np.random.default_rng(self.seed)
            drawn = {k: d.sample(rng, self.samples) for k, d in self.random.items()}
            randoms = [{k: drawn[k][i] for k in self.random} for i in range(self.samples)]
        return [{**g, **c, **r} for g in grid for c in cases for r in randoms]

    def scenario_path(self) -> Path:
        return Path(self.scenario).resolve()

    def out_dir(self, override: str | Path | None = None) -> Path | None:
        return Path(override) if override is not None else (Path(self.output) if self.output is not None else None)


def load_sweep(path: str | Path) -> Sweep:
    """Parse and check a sweep file (paths inside are relative to it)."""
    from cosim.formats.scenario import read_toml

    path = Path(path)
    where = str(path)
    data = read_toml(path)
    for key in data:
        if key not in SWEEP_KEYS:
            raise ConfigError(f"{where}: unknown key {key!r}{did_you_mean(key, SWEEP_KEYS)}")
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise ConfigError(f"{where}: needs scenario = \"path/to/scenario.toml\" (the base scenario)")
    base = path.parent
    scenario = Path(data["scenario"])
    scenario = scenario if scenario.is_absolute() else base / scenario
    output = data.get("output")
    if output is not None:
        if not isinstance(output, str):
            raise ConfigError(f"{where}: output must be a folder path, not {output!r}")
        output = Path(output) if Path(output).is_absolute() else base / output

    def table(key: str) -> dict:
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: {key} must be a table ([{key}]), not {type(value).__name__}")
        return value

    grid = _flatten(table("grid"), leaf=lambda t: any(k in t for k in GRID_SPECS))
    rnd = table("random")
    for key in rnd:
        if key not in RANDOM_KEYS:
            hint = " (parameters go in [random.parameters])" if "." in key or key not in RANDOM_KEYS else ""
            raise ConfigError(f"{where}: [random] unknown key {key!r}{did_you_mean(key, RANDOM_KEYS)}{hint}")
    rparams = rnd.get("parameters", {})
    if not isinstance(rparams, dict):
        raise ConfigError(f"{where}: [random] parameters must be a table ([random.parameters])")
    rparams = _flatten(rparams, leaf=lambda t: "distribution" in t)
    cases = data.get("cases", [])
    if not isinstance(cases, list):
        raise ConfigError(f"{where}: cases must be an array of tables ([[cases]])")
    metrics = dict(table("metrics"))
    window = metrics.pop("window", None)
    per_run_csv = data.get("per_run_csv", "none")
    for key, kind in (("parquet", bool), ("reuse", bool)):
        if key in data and not isinstance(data[key], kind):
            raise ConfigError(f"{where}: {key} must be true or false, not {data[key]!r}")
    return Sweep(scenario=scenario, grid=grid, cases=cases, random=rparams, samples=rnd.get("samples", 0),
                 seed=rnd.get("seed", 0), fixed=table("fixed"), metrics=metrics, window=window,
                 stop_time=data.get("stop_time"), output=output, per_run_csv=per_run_csv,
                 parquet=data.get("parquet", False), reuse=data.get("reuse", True), timeout=data.get("timeout"),
                 title=data.get("title", ""), where=where)


# planning: checks against the scenario, run ids ---------------------------------------------------------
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
        if v.causality not in ("parameter", "input", "structuralParameter") and not (
                v.causality == "local" and v.variability != "constant"):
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


def _resolved(scenario: Any) -> str:
    """The scenario after merging component configs and overrides, as canonical text."""
    def plain(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
        return str(obj)      # paths

    data = {"experiment": scenario.experiment, "output": scenario.output, "order": scenario.order,
            "components": scenario.components, "connections": scenario.connections, "events": scenario.events}
    return json.dumps(data, sort_keys=True, default=plain)


_DIGESTS: dict[tuple, str] = {}


def _file_digest(path: Path) -> str:
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    found = _DIGESTS.get(key)
    if found is None:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        found = _DIGESTS[key] = h.hexdigest()
    return found


def _source_files(spec: Any, comp: Any) -> list[Path]:
    """The files a component is made of: its FMU, or the module of its Python class and of the class's bases."""
    import importlib.util
    import inspect

    if spec.fmu is not None:
        path = getattr(comp, "path", None)     # the file the built component loaded (resolving builtins costs more)
        return [Path(path) if path is not None else Path(spec.resolve_fmu())]
    files: list[Path] = []
    module = str(spec.cls).partition(":")[0]
    if module.endswith(".py"):
        files.append(Path(module) if Path(module).is_absolute() else spec.base_dir / module)
    else:
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is not None and found.origin and Path(found.origin).is_file():
            files.append(Path(found.origin))
    for cls in type(comp).__mro__[1:]:
        try:
            files.append(Path(inspect.getfile(cls)))
        except (TypeError, OSError):
            pass           # built-in classes (object) have no source file
    return files


@functools.cache
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("exo-cosim")
    except PackageNotFoundError:
        return "unknown"


def _fingerprint(scenario: Any, resolved: str, system: Any) -> str:
    """A hash of everything the runs of a scenario depend on besides their parameters: the resolved scenario
    (component configs merged), every FMU file, the source of every Python component class, the package version."""
    h = hashlib.sha256(f"exo-cosim {_version()}\0{resolved}".encode())
    for name, spec in scenario.components.items():
        for file in _source_files(spec, system.component(name)):
            h.update(f"\0{name}\0{file.name}\0{_file_digest(file) if file.is_file() else 'missing'}".encode())
    return h.hexdigest()


def _run_id(scenario_bytes: bytes, stop_time: float | None, params: Mapping[str, Any],
            metrics: Sequence[Metric]) -> str:
    text = json.dumps({"stop_time": stop_time, "parameters": sorted(params.items()),
                       "metrics": [(m.name, m.expr, list(m.window)) for m in metrics]}, sort_keys=True)
    return hashlib.sha256(scenario_bytes + b"\0" + text.encode()).hexdigest()[:16]


def plan(sweep: Sweep, out_dir: Path | None = None) -> Plan:
    """The sweep's runs, checked against its scenario before anything runs."""
    from cosim.formats.scenario import load_scenario

    path = sweep.scenario_path()
    if not path.exists():
        raise ConfigError(f"{sweep.where}: scenario {str(sweep.scenario)!r} not found")
    scenario = load_scenario(path, stop_time=sweep.stop_time)
    resolved = _resolved(scenario)
    system = _checking_system(path, scenario, sweep.stop_time, resolved)
    record = _check_against_scenario(sweep, scenario, system, csv=sweep.per_run_csv != "none")
    base = _fingerprint(scenario, resolved, system)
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


# backends ------------------------------------------------------------------------------------------------
class WorkerStartError(CosimError):
    """The local worker processes of a sweep die before they can take a run."""


_POOLS: dict[int, Any] = {}
_NO_MAIN_GUARD = ("the sweep's worker processes could not start: each one died before taking a run (its error is "
                  "printed above). From a Python script, keep the script's top-level code under "
                  "`if __name__ == \"__main__\":` (workers are started with spawn, which imports the script again "
                  "in each one)")
POLL = 0.25        # s between checks of the runs in progress, when runs have a time limit


def shutdown_workers() -> None:
    """Stop the local worker processes kept between sweeps (they also stop when this process exits)."""
    import shutil

    for pool, markers in _POOLS.values():
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(markers, ignore_errors=True)
    _POOLS.clear()


def _remove_markers() -> None:
    """At exit: the marker folders of the pools still open (their processes stop with this one)."""
    import shutil

    for _, markers in _POOLS.values():
        shutil.rmtree(markers, ignore_errors=True)


def _pool(workers: int) -> tuple[Any, str]:
    """A pool of `workers` local processes and the folder where its workers announce that they started
    (ready-PID) and the run in progress (PID, holding the run id)."""
    import atexit
    import multiprocessing
    import shutil
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    from cosim.studies.worker import init_pool_worker

    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # this process is a worker still importing the main script (spawn), which started a sweep itself
        raise WorkerStartError(_NO_MAIN_GUARD)
    found = _POOLS.get(workers)
    if found is None or getattr(found[0], "_broken", False):
        if found is not None:
            found[0].shutdown(wait=False)
            shutil.rmtree(found[1], ignore_errors=True)
        if not _POOLS:
            atexit.unregister(_remove_markers)
            atexit.register(_remove_markers)
        markers = tempfile.mkdtemp(prefix="cosim-sweep-")
        # spawn: a fresh interpreter per worker, no native state inherited from this process
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=init_pool_worker, initargs=(markers, os.getpid()))
        found = _POOLS[workers] = (pool, markers)
    return found


def _lost(task: RunTask, status: str, error: str) -> dict[str, Any]:
    return {"case": task.case, "run_id": task.run_id, "status": status, "metrics": {}, "worker": "",
            "csv": None, "wall_time": math.nan, "error": error}


def _crashed(task: RunTask, exc: BaseException) -> dict[str, Any]:
    return _lost(task, "failed", f"the worker process died during this run, without a Python error (a crash in "
                                 f"native code such as an FMU is the usual cause; {type(exc).__name__}: {exc})")


def _in_progress(markers: str) -> dict[str, tuple[int, float]]:
    """{run id: (worker pid, seconds since the run started)} of the runs in the pool's workers now."""
    now = time.time()
    out = {}
    for p in Path(markers).iterdir():
        if p.name.isdigit():
            try:
                out[p.read_text()] = (int(p.name), now - p.stat().st_mtime)
            except OSError:
                pass        # the run ended meanwhile
    return out


def _grace(limit: float) -> float:
    """Time past a run's limit before its worker is killed: the worker's own alarm stops Python code at the
    limit (and reports the time reached); killing is for code that never returns to Python (a native hang)."""
    return max(2.0, 0.25 * limit)


def _local_runs(tasks: list[RunTask], workers: int, retry: bool = True) -> Iterator[dict[str, Any]]:
    """Runs on a pool of local processes. A worker crash breaks the whole pool: the runs that were in a
    worker at that moment (announced in the pool's marker folder) are retried alone (retry=False: failed),
    and failed if they crash alone; the runs only queued go to a fresh pool. A run past its time limit (plus a grace) has its
    worker killed and is recorded as 'timeout'. Workers that die before taking a run raise WorkerStartError."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    limits = {t.run_id: t.timeout for t in tasks if t.timeout is not None}
    pending = list(tasks)
    futures: dict[Any, RunTask] = {}
    killed: dict[str, float] = {}
    fruitless = 0
    try:
        while pending:
            pool, markers = _pool(workers)
            futures = {pool.submit(run_case, t): t for t in pending}
            broken: list[RunTask] = []
            waiting = set(futures)
            finished = 0
            while waiting:
                done, waiting = wait(waiting, timeout=POLL if limits else None, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: futures[f].case):
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        broken.append(futures[fut])
                    else:
                        finished += 1
                        yield row
                if limits and waiting:
                    for run_id, (pid, age) in _in_progress(markers).items():
                        limit = limits.get(run_id)
                        if limit is not None and age > limit + _grace(limit) and run_id not in killed:
                            killed[run_id] = age
                            with contextlib.suppress(OSError):
                                os.kill(pid, signal.SIGKILL)
            if not broken:
                break
            if not any(p.name.startswith("ready-") for p in Path(markers).iterdir()):
                raise WorkerStartError(_NO_MAIN_GUARD)
            running = _in_progress(markers)
            stopped = sorted((t for t in broken if t.run_id in killed), key=lambda t: t.case)
            for task in stopped:
                limit = limits[task.run_id]
                yield _lost(task, "timeout", f"the run did not return within its time limit of {limit:g} s "
                                             f"(wall clock): its worker process was stopped after "
                                             f"{killed[task.run_id]:.1f} s and replaced (time reached unknown)")
            broken = [t for t in broken if t.run_id not in killed]
            suspects = sorted((t for t in broken if t.run_id in running), key=lambda t: t.case)
            pending = sorted((t for t in broken if t.run_id not in running), key=lambda t: t.case)
            fruitless = 0 if finished or suspects or stopped else fruitless + 1
            if fruitless >= 2:
                raise WorkerStartError("the sweep's worker pool broke twice without finishing a run or showing "
                                       "which run broke it; stopping instead of starting workers again")
            for task in suspects:
                if not retry:
                    yield _crashed(task, BrokenProcessPool("the run crashed its worker again, alone"))
                elif task.run_id in limits:
                    yield from _local_runs([task], 1, retry=False)
                else:
                    yield from _alone(task)
    finally:
        for fut in futures:
            fut.cancel()


def _alone(task: RunTask) -> Iterator[dict[str, Any]]:
    from concurrent.futures.process import BrokenProcessPool

    single, _ = _pool(1)
    try:
        yield single.submit(run_case, task).result()
    except BrokenProcessPool as exc:
        yield _crashed(task, exc)


def _scheduler_address(scheduler: str) -> str:
    return scheduler if "://" in scheduler else f"tcp://{scheduler}"


def _dask_client(scheduler: Any) -> tuple[Any, bool]:
    """(client, owned): a connected client, or a one-line ConfigError when the scheduler cannot be reached."""
    import socket
    from urllib.parse import urlsplit

    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs Dask distributed: pip install 'dask[distributed]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if isinstance(scheduler, str):
        address = _scheduler_address(scheduler)
        parts = urlsplit(address)
        try:
            port = parts.port
        except ValueError:
            port = None
        if parts.scheme == "tcp":
            if not parts.hostname or port is None:
                raise ConfigError(f"--scheduler {scheduler!r}: give the Dask scheduler as tcp://HOST:PORT")
            try:
                socket.create_connection((parts.hostname, port), timeout=5.0).close()
            except OSError as exc:
                raise ConfigError(f"--scheduler {scheduler!r}: the Dask scheduler is unreachable "
                                  f"({exc.strerror or exc}); start one (`dask scheduler`) or check the address"
                                  ) from None
        scheduler = address
    try:
        return Client(scheduler, timeout=10), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--scheduler {scheduler!r}: cannot connect to the Dask scheduler "
                          f"({type(exc).__name__}: {exc})") from None


def _dask_runs(tasks: list[RunTask], client: Any) -> Iterator[dict[str, Any]]:
    from distributed import as_completed

    futures = {}
    try:
        for t in tasks:
            futures[client.submit(run_case, t, key=f"cosim-run-{t.case}-{t.run_id}", pure=False)] = t
        for fut in as_completed(list(futures)):
            try:
                yield fut.result()
            except Exception as exc:
                yield _crashed(futures[fut], exc)
    finally:
        for fut in futures:
            fut.cancel()


def _serial_runs(tasks: list[RunTask]) -> Iterator[dict[str, Any]]:
    for t in tasks:
        yield run_case(t)


# results -------------------------------------------------------------------------------------------------
def _read_journal(path: Path) -> dict[str, dict[str, Any]]:
    """The runs recorded in a journal, the last record of each run id winning."""
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue   # a line cut short by an interruption
            if (isinstance(row, dict) and isinstance(row.get("run_id"), str) and isinstance(row.get("metrics"), dict)
                    and isinstance(row.get("status"), str)):
                done[row["run_id"]] = row
    return done


def _open_journal(path: Path) -> Any:
    """The journal opened for appending, after cutting a last line left unfinished by a crash (so the next
    record starts on a line of its own)."""
    if path.exists():
        with open(path, "rb+") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)
    return open(path, "a", encoding="utf-8")


def _append(journal: Any, row: dict[str, Any]) -> None:
    journal.write(json.dumps(row) + "\n")
    journal.flush()
    os.fsync(journal.fileno())     # on disk before the next run is reported: a power cut loses no finished run


def _summary(plan_: Plan, results: Mapping[str, dict[str, Any]], out_dir: Path | None):
    import pandas as pd

    rows = []
    for task in plan_.tasks:
        res = results.get(task.run_id)
        if res is None:
            continue
        row: dict[str, Any] = {"case": task.case, "run_id": task.run_id}
        row.update({p: task.parameters.get(p) for p in plan_.parameters})
        row.update({m: res["metrics"].get(m, math.nan) for m in plan_.metrics})
        row.update(status=res["status"], error=res.get("error", ""), wall_time=res.get("wall_time", math.nan),
                   worker=res.get("worker", ""))
        csv = res.get("csv")
        if csv is not None and out_dir is not None:
            try:
                csv = str(Path(csv).resolve().relative_to(out_dir.resolve()))
            except ValueError:
                pass
        row["csv"] = csv or ""
        row["fingerprint"] = res.get("fingerprint", "")
        rows.append(row)
    columns = ["case", "run_id", *plan_.parameters, *plan_.metrics, "status", "error", "wall_time", "worker", "csv",
               "fingerprint"]
    frame = pd.DataFrame(rows, columns=columns)
    for m in plan_.metrics:
        frame[m] = frame[m].astype(float)
    return frame.sort_values("case", kind="stable").reset_index(drop=True)


def _replace(target: Path, write: Any) -> None:
    """Write a file through a temporary one and a rename: readers and a crash see the old or the new file."""
    tmp = target.with_name(target.name + ".tmp")
    write(tmp)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    tmp.replace(target)
    with contextlib.suppress(OSError):      # the rename itself on disk (POSIX; not possible on Windows)
        fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _write_summary(frame: Any, out_dir: Path, parquet: bool) -> None:
    _replace(out_dir / "summary.csv", lambda p: frame.to_csv(p, index=False))
    if parquet:
        try:
            _replace(out_dir / "summary.parquet", lambda p: frame.to_parquet(p, index=False))
        except ImportError as exc:
            raise ConfigError(f"parquet = true needs a Parquet engine: pip install pyarrow ({exc})") from None


def run_sweep(sweep: Sweep | str | Path, out_dir: str | Path | None = None, workers: int = 1,
              scheduler: Any = None, progress: bool = False, retry_failed: bool = False,
              timeout: float | None = None, keep_stale: bool = False) -> pd.DataFrame:
    """Run every case of a sweep (or sweep file) not already finished in `out_dir`; return the summary.

    workers: 1 runs in this process; N > 1 on N local worker processes (kept for later sweeps).
    scheduler: a Dask scheduler address ('tcp://host:8786') or a distributed.Client; overrides workers.
    timeout: wall-clock limit of each run in s (overrides the sweep's `timeout`); runs with a limit go to
    worker processes (even with workers=1), so that one that never returns can be stopped.
    keep_stale: accept finished runs whose fingerprint no longer matches (by default they run again).
    The summary (pandas DataFrame, one row per case, sorted by case) has the case index, run id, the varied
    parameters, the metrics, status ('ok', 'failed' or 'timeout'), error, wall_time (s), worker, the per-run
    CSV and the run's fingerprint; ``summary.attrs["stale"]`` counts the stale runs that ran again.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError(f"workers must be a whole number >= 1, not {workers!r}")
    if timeout is not None:
        sweep = dataclasses.replace(sweep, timeout=_timeout(timeout, "--timeout"))
    client, own_client = _dask_client(scheduler) if scheduler is not None else (None, False)
    try:
        return _run(sweep, sweep.out_dir(out_dir), workers, client, progress, retry_failed, keep_stale)
    finally:
        if own_client:
            client.close()


def _run(sweep: Sweep, folder: Path | None, workers: int, client: Any, progress: bool, retry_failed: bool,
         keep_stale: bool) -> pd.DataFrame:
    the_plan = plan(sweep, folder)
    fingerprints = {t.run_id: t.fingerprint for t in the_plan.tasks}
    results: dict[str, dict[str, Any]] = {}
    stale: list[str] = []
    journal = None
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        results = {k: v for k, v in _read_journal(folder / "runs.jsonl").items() if k in fingerprints}
        if retry_failed:
            results = {k: v for k, v in results.items() if v["status"] == "ok"}
        stale = [k for k, v in results.items() if v.get("fingerprint") != fingerprints[k]]
        if not keep_stale:
            for k in stale:
                del results[k]
    todo = [t for t in the_plan.tasks if t.run_id not in results]
    if stale and (progress or not keep_stale):
        print(f"{sweep.where}: {len(stale)} finished run{'s are' if len(stale) > 1 else ' is'} stale (the scenario, a "
              f"component config, an FMU, a Python component or the package changed since); "
              + ("keeping them (--keep-stale)" if keep_stale else "running them again (--keep-stale keeps them)"),
              file=sys.stderr)
    if progress and results:
        print(f"{sweep.where}: {len(the_plan.tasks) - len(todo)} of {len(the_plan.tasks)} runs already finished "
              f"in {folder}; running {len(todo)}", file=sys.stderr)
    if client is not None:
        stream = _dask_runs(todo, client)
    elif todo and (workers > 1 and len(todo) > 1 or sweep.timeout is not None):
        stream = _local_runs(todo, workers)
    else:
        stream = _serial_runs(todo)
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="run", desc="sweep", mininterval=0.5, dynamic_ncols=True)
    failed = 0
    try:
        if folder is not None:
            journal = _open_journal(folder / "runs.jsonl")
        for row in stream:
            row["fingerprint"] = fingerprints[row["run_id"]]
            results[row["run_id"]] = row
            if journal is not None:
                _append(journal, row)
            failed += row["status"] != "ok"
            if bar is not None:
                bar.set_postfix_str(f"failed {failed}", refresh=False)
                bar.update(1)
    finally:
        if hasattr(stream, "close"):
            stream.close()
        if bar is not None:
            bar.close()
        if journal is not None:
            journal.close()
        frame = _summary(the_plan, results, folder)
        if folder is not None:
            _write_summary(frame, folder, sweep.parquet)
    frame.attrs["stale"] = 0 if keep_stale else len(stale)
    return frame


def plot_sweep(summary: Any, metric: str, x: str, y: str | None = None, output: str | Path | None = None,
               ax: Axes | None = None) -> Axes:
    """Metric against one parameter (a line per value of `y`, or a heat map for two with `y`); returns the axes.

    Runs that share the plotted parameters (Monte Carlo samples) are averaged; failed runs are left out.
    """
    from cosim.studies.sweep_plot import plot_summary

    return plot_summary(summary, metric, x, y, output=output, ax=ax)


def summary_columns_for_comparison(frame: pd.DataFrame) -> pd.DataFrame:
    """The summary without the columns that differ between identical sweeps (wall time, worker)."""
    return frame.drop(columns=[c for c in ("wall_time", "worker") if c in frame.columns])
