"""A sweep's design: the base scenario, a grid, explicit cases and random samples (their Cartesian product),
fixed parameters and the metrics of each run; `load_sweep` reads it from a sweep file (cosim.studies.sweep has
the file format)."""
from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.tomlfile import flatten_dotted, read_toml
from cosim.studies.metrics import Metric, compile_metric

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


def _parameter_keys(table: Mapping[str, Any], leaf: Any) -> dict[str, Any]:
    """{'controller': {'c': [..]}} -> {'controller.c': [..]} (an unquoted dotted TOML key): one level is
    flattened, and a table under a 'component.variable' key, or one `leaf` accepts, stays whole (a grid spec or
    a distribution table, also a misspelt one, which its own check then names)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, Mapping) and "." not in k and not leaf(v):
            out.update({f"{k}.{name}": value for name, value in v.items()})
        else:
            out[k] = v
    return out


def check_timeout(value: Any, where: str) -> float | None:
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
    folder: Path | None = None       # the sweep file's folder: paths in run fingerprints are relative to it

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
            cases.append({k: _plain(v) for k, v in flatten_dotted(case).items()})
        self.cases = cases
        self.random = {k: _distribution(v, f"{w}: [random.parameters] {k}") for k, v in self.random.items()}
        for key, value, what in (("samples", self.samples, "a whole number >= 0"),
                                 ("seed", self.seed, "a whole number >= 0")):
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ConfigError(f"{w}: [random] {key} must be {what}, not {value!r}")
        if self.random and self.samples < 1:
            raise ConfigError(f"{w}: [random] has parameters but samples = {self.samples}; give samples >= 1")
        runs = math.prod(len(v) for v in self.grid.values()) * max(1, len(self.cases)) * (
            self.samples if self.random else 1)
        if runs > MAX_RUNS:
            raise ConfigError(f"{w}: the design has {runs} runs; a sweep takes at most {MAX_RUNS} (split it into "
                              "several sweeps)")
        self.fixed = {k: _plain(v) for k, v in flatten_dotted(self.fixed).items()}
        if self.per_run_csv not in PER_RUN_CSV:
            raise ConfigError(f"{w}: per_run_csv must be one of {', '.join(map(repr, PER_RUN_CSV))}, not "
                              f"{self.per_run_csv!r}{did_you_mean(str(self.per_run_csv), PER_RUN_CSV)}")
        if self.stop_time is not None and not _is_number(self.stop_time):
            raise ConfigError(f"{w}: stop_time must be a number of seconds, not {self.stop_time!r}")
        self.timeout = check_timeout(self.timeout, f"{w}: timeout")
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

    grid = _parameter_keys(table("grid"), lambda t: any(k in t for k in GRID_SPECS))
    rnd = table("random")
    for key in rnd:
        if key not in RANDOM_KEYS:
            hint = " (parameters go in [random.parameters])" if "." in key or key not in RANDOM_KEYS else ""
            raise ConfigError(f"{where}: [random] unknown key {key!r}{did_you_mean(key, RANDOM_KEYS)}{hint}")
    rparams = rnd.get("parameters", {})
    if not isinstance(rparams, dict):
        raise ConfigError(f"{where}: [random] parameters must be a table ([random.parameters])")
    rparams = _parameter_keys(rparams, lambda t: "distribution" in t)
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
                 title=data.get("title", ""), where=where, folder=base)
