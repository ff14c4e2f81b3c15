"""Run metrics: a small, safe expression language over the recorded columns, evaluated over a time window.

An expression is parsed with :mod:`ast` and only a whitelist of node types, functions and constants is
accepted, so text from a sweep file is never handed to ``eval``. Column references are dotted names
(``controller.e``, ``sensor.F_L_sample``, ``time``) or ``col("name")`` for names that are not identifiers.
Examples::

    max(abs(controller.e))
    rms(col("sensor.F_L_sample") - col("reference.F_d"))
    mean(abs(controller.u) > 0.009)          # fraction of the window spent near saturation
    integral(controller.e ** 2)              # trapezoidal integral over time

Evaluation cost is bounded: every number is a numpy float64 (an overflow gives inf, never a giant integer),
and an expression longer than MAX_LENGTH characters, with more than MAX_NODES nodes, nested deeper than
MAX_DEPTH, with a non-finite literal or a constant exponent beyond MAX_EXPONENT is refused at parse time.
"""
from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError, did_you_mean

__all__ = ["Metric", "CompiledMetric", "compile_metric", "FUNCTIONS", "peak_abs", "rms"]


def rms(x: Any) -> float:
    """Root mean square of the samples."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x)))


def peak_abs(x: Any) -> float:
    """The largest absolute value of the samples."""
    return float(np.max(np.abs(np.asarray(x, dtype=float))))


def _reduce(fn: Callable[[Any], Any]) -> Callable[[Any], float]:
    def reduce(x: Any) -> float:
        x = np.asarray(x, dtype=float)
        if x.ndim and x.size == 0:
            raise ValueError("no samples in the window")
        return float(fn(x))
    reduce.__name__ = getattr(fn, "__name__", "reduce")
    return reduce


def _last(x: Any) -> float:
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return float(x[-1])


def _first(x: Any) -> float:
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return float(x[0])


def _percentile(x: Any, q: Any) -> float:
    q = np.asarray(q, dtype=float)
    if q.ndim:
        raise ValueError("percentile(x, q) takes one number q in [0, 100], not a signal")
    return float(np.percentile(np.asarray(x, dtype=float), q))


FUNCTIONS: dict[str, Callable[..., Any]] = {
    # reductions over the window -> one number
    "max": _reduce(np.max), "min": _reduce(np.min), "mean": _reduce(np.mean), "rms": _reduce(rms),
    "std": _reduce(np.std), "var": _reduce(np.var), "sum": _reduce(np.sum), "median": _reduce(np.median),
    "ptp": _reduce(np.ptp), "first": _reduce(_first), "last": _reduce(_last),
    "percentile": _percentile,
    # element-wise
    "abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "log10": np.log10, "sin": np.sin,
    "cos": np.cos, "tan": np.tan, "sign": np.sign, "clip": np.clip, "maximum": np.maximum, "minimum": np.minimum,
    "where": np.where, "diff": np.diff,
}
# functions that need the time column of the window: integral(x) and derivative-free time averages
TIME_FUNCTIONS = ("integral",)
# arguments each function takes (checked at parse time: numpy's ufuncs would take a third one as `out`)
ARITY = {**{f: 1 for f in FUNCTIONS}, "percentile": 2, "clip": 3, "maximum": 2, "minimum": 2, "where": 3,
         "integral": 1}
CONSTANTS = {"pi": np.float64(math.pi), "inf": np.float64(math.inf), "nan": np.float64(math.nan)}
# bounds checked at parse time, so that evaluating any accepted expression costs a few array passes per node
MAX_LENGTH = 2000
MAX_NODES = 500
MAX_DEPTH = 100
MAX_EXPONENT = 1000.0

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow, ast.Mod: operator.mod, ast.FloorDiv: operator.floordiv}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos,
          ast.Not: lambda x: np.asarray(np.logical_not(x), dtype=float)}   # true = 1.0, like comparisons
_COMPARE = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
            ast.Eq: operator.eq, ast.NotEq: operator.ne}
_BOOL = {ast.And: np.logical_and, ast.Or: np.logical_or}


@dataclass(frozen=True)
class Metric:
    """A named expression over the recorded columns, evaluated on the rows with t_start <= time <= t_end."""

    name: str
    expr: str
    window: tuple[float | None, float | None] = (None, None)


def _dotted(node: ast.AST) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


class CompiledMetric:
    """A checked expression: the columns it reads and a function of a {column: array} mapping."""

    def __init__(self, metric: Metric, where: str = "") -> None:
        self.metric = metric
        self.where = where or f"metric {metric.name!r}"
        self.columns: list[str] = []
        text = metric.expr.strip() if isinstance(metric.expr, str) else metric.expr
        if not isinstance(text, str):
            raise ConfigError(f"{self.where}: the expression must be a string, not {metric.expr!r}")
        if len(text) > MAX_LENGTH:
            raise ConfigError(f"{self.where}: the expression has {len(text)} characters; at most {MAX_LENGTH} "
                              "are allowed")
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as exc:
            raise ConfigError(f"{self.where}: {_short(metric.expr)} is not a valid expression ({exc.msg})") from None
        except (RecursionError, MemoryError, ValueError):
            raise ConfigError(f"{self.where}: {_short(metric.expr)} is nested too deeply to parse") from None
        self._tree = tree.body
        self._nodes = 0
        self._check(self._tree)

    def _count(self, depth: int) -> None:
        self._nodes += 1
        if self._nodes > MAX_NODES:
            raise self._fail(f"more than {MAX_NODES} terms")
        if depth > MAX_DEPTH:
            raise self._fail(f"nesting deeper than {MAX_DEPTH} levels")

    # checking ------------------------------------------------------------------------------------
    def _fail(self, what: str) -> ConfigError:
        return ConfigError(f"{self.where}: {what} in {_short(self.metric.expr)}")

    def _column(self, name: str) -> None:
        if name not in self.columns:
            self.columns.append(name)

    def _check(self, node: ast.AST, depth: int = 0) -> None:
        self._count(depth)
        depth += 1
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self._fail(f"constant {_short(node.value)} is not a number")
            if not math.isfinite(_as_float(node.value)):
                raise self._fail(f"constant {_short(node.value)} is not a finite float64 (write inf for infinity)")
        elif isinstance(node, ast.Name):
            if node.id in FUNCTIONS or node.id in TIME_FUNCTIONS:
                raise self._fail(f"function {node.id!r} used without arguments")
            if node.id not in CONSTANTS:
                self._column(node.id)
        elif isinstance(node, ast.Attribute):
            name = _dotted(node)
            if name is None:
                raise self._fail("attribute access on an expression")
            self._column(name)
        elif isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                raise self._fail(f"operator {type(node.op).__name__} is not allowed")
            self._check(node.left, depth)
            self._check(node.right, depth)
            if isinstance(node.op, ast.Pow):
                p = _constant_value(node.right)
                if p is not None and not abs(p) <= MAX_EXPONENT:
                    raise self._fail(f"the exponent {p:g} is beyond +-{MAX_EXPONENT:g}")
        elif isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNARY:
                raise self._fail(f"operator {type(node.op).__name__} is not allowed")
            self._check(node.operand, depth)
        elif isinstance(node, ast.Compare):
            if any(type(op) not in _COMPARE for op in node.ops):
                raise self._fail("only <, <=, >, >=, ==, != comparisons are allowed")
            for n in [node.left, *node.comparators]:
                self._check(n, depth)
        elif isinstance(node, ast.BoolOp):
            for n in node.values:
                self._check(n, depth)
        elif isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.keywords:
                raise self._fail("only calls like name(arg, ...) without keywords are allowed")
            fname = node.func.id
            if fname == "col":
                if len(node.args) != 1 or not (isinstance(node.args[0], ast.Constant)
                                               and isinstance(node.args[0].value, str)):
                    raise self._fail('col() takes one quoted column name, e.g. col("plant.F_L")')
                self._column(node.args[0].value)
                return
            if fname not in FUNCTIONS and fname not in TIME_FUNCTIONS:
                known = [*FUNCTIONS, *TIME_FUNCTIONS, "col"]
                raise self._fail(f"unknown function {fname!r}{did_you_mean(fname, known)}")
            n = ARITY[fname]
            if len(node.args) != n or any(isinstance(a, ast.Starred) for a in node.args):
                raise self._fail(f"{fname}() takes {n} argument{'s' if n > 1 else ''}, not {len(node.args)}")
            for a in node.args:
                self._check(a, depth)
        else:
            raise self._fail(f"{type(node).__name__} expressions are not allowed")

    def check_columns(self, available: Iterable[str]) -> None:
        """Raise a ConfigError naming the first referenced column that `available` lacks."""
        available = list(available)
        for c in self.columns:
            if c not in available:
                raise ConfigError(f"{self.where}: no recorded signal {c!r}{did_you_mean(c, available)}")

    # evaluation ----------------------------------------------------------------------------------
    def evaluate(self, data: Mapping[str, Any], time: Sequence[float] | None = None) -> float:
        """The metric's value over `data` ({column: array over the window}); `time` is the window's time column."""
        t = np.asarray(data["time"] if time is None else time, dtype=float)
        with np.errstate(all="ignore"):
            value = self._eval(self._tree, data, t)
        value = np.asarray(value, dtype=float)
        if value.ndim != 0:
            raise ValueError(f"{self.where}: {self.metric.expr!r} gives {value.size} values, not one number; "
                             "reduce it with max, mean, rms, last, ...")
        return float(value)

    def _eval(self, node: ast.AST, data: Mapping[str, Any], t: np.ndarray) -> Any:
        ev = self._eval
        if isinstance(node, ast.Constant):
            return np.float64(node.value)
        if isinstance(node, ast.Name):
            return CONSTANTS[node.id] if node.id in CONSTANTS else np.asarray(data[node.id], dtype=float)
        if isinstance(node, ast.Attribute):
            return np.asarray(data[_dotted(node)], dtype=float)
        if isinstance(node, ast.BinOp):
            return _BINOPS[type(node.op)](ev(node.left, data, t), ev(node.right, data, t))
        if isinstance(node, ast.UnaryOp):
            return _UNARY[type(node.op)](ev(node.operand, data, t))
        if isinstance(node, ast.Compare):
            left = ev(node.left, data, t)
            result: Any = True
            for op, comp in zip(node.ops, node.comparators):
                right = ev(comp, data, t)
                result = np.logical_and(result, _COMPARE[type(op)](left, right))
                left = right
            return np.asarray(result, dtype=float)
        if isinstance(node, ast.BoolOp):
            values = [ev(v, data, t) for v in node.values]
            out = values[0]
            for v in values[1:]:
                out = _BOOL[type(node.op)](out, v)
            return np.asarray(out, dtype=float)
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        fname = node.func.id
        if fname == "col":
            return np.asarray(data[node.args[0].value], dtype=float)  # type: ignore[attr-defined]
        args = [ev(a, data, t) for a in node.args]
        if fname == "integral":
            if len(args) != 1:
                raise ValueError(f"{self.where}: integral() takes one argument")
            y = np.broadcast_to(np.asarray(args[0], dtype=float), t.shape)
            return float(np.sum((y[1:] + y[:-1]) * np.diff(t)) / 2.0) if t.size > 1 else 0.0
        return FUNCTIONS[fname](*args)


def _short(value: Any, limit: int = 60) -> str:
    """repr(value), cut to `limit` characters: an error message quotes a hostile expression, not all of it."""
    try:
        text = repr(value)
    except ValueError:          # an integer too long to print
        return "<a number too long to print>"
    return text if len(text) <= limit else text[:limit] + "...'"


def _as_float(value: int | float) -> float:
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _constant_value(node: ast.AST) -> float | None:
    """The value of a constant sub-expression made of literals, + - * / ** and unary signs, in float64 (None
    if it reads a column or calls a function); used to bound exponents such as 9**9**9 before evaluation."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return _as_float(node.value)
    if isinstance(node, ast.Name) and node.id in CONSTANTS:
        return float(CONSTANTS[node.id])
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _constant_value(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        a, b = _constant_value(node.left), _constant_value(node.right)
        if a is None or b is None:
            return None
        with np.errstate(all="ignore"):
            return float(_BINOPS[type(node.op)](np.float64(a), np.float64(b)))
    return None


def compile_metric(metric: Metric, where: str = "") -> CompiledMetric:
    """Parse and check a metric expression (ConfigError on anything outside the language)."""
    return CompiledMetric(metric, where)


def evaluate_metrics(metrics: Sequence[CompiledMetric], columns: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Every metric over its window of the recorded `columns` ({name: full-length array}, with 'time')."""
    t = np.asarray(columns["time"], dtype=float)
    out: dict[str, float] = {}
    for m in metrics:
        lo, hi = m.metric.window
        mask = np.ones(t.shape, dtype=bool)
        if lo is not None:
            mask &= t >= lo - 1e-12
        if hi is not None:
            mask &= t <= hi + 1e-12
        if not mask.any():
            raise ValueError(f"{m.where}: the window [{lo}, {hi}] s holds no recorded row")
        window = {c: np.asarray(columns[c])[mask] for c in [*m.columns, "time"] if c in columns}
        out[m.metric.name] = m.evaluate(window, t[mask])
    return out
