"""Metric expressions have bounded cost: hostile expressions are refused at parse time or give inf, fast."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from cosim.cli import main
from cosim.core.errors import ConfigError
from cosim.studies.metrics import MAX_DEPTH, MAX_EXPONENT, MAX_LENGTH, Metric, compile_metric
from paths import TESTS

T = np.linspace(0.0, 1.0, 1001)
DATA = {"time": T, "controller.u": np.sin(T), "controller.e": np.cos(T)}
LAG = TESTS / "sweep_data" / "lag.toml"

REFUSED = [   # (expression, words of the error)
    ("10**10**10", "exponent 1e+10"),
    ("max(controller.u) * 9**9**9", "exponent 3.8742e+08"),
    ("2 ** -9999", "exponent -9999"),
    ("max(controller.u) ** (2 ** 10)", "exponent 1024"),
    ("max(controller.u) ** (1e3 + 1)", "exponent 1001"),
    ("1" * 400, "not a finite float64"),
    ("1e999 * max(controller.u)", "not a finite float64"),
    ("9" * 5000, "characters"),
    ("-" * 1990 + "1", "nesting deeper"),
    ("abs(" * 150 + "controller.u" + ")" * 150, "nesting deeper"),
    ("-(-" * 300 + "1" + ")" * 300, "nested too deeply"),
    ("not " * 400 + "1", "nesting deeper"),
    ("1<" * 600 + "1", "more than 500 terms"),
    ("+".join(["1"] * 150), "nesting deeper"),
    ("(" * 300 + "1" + ")" * 300, "not a valid expression"),
    ("maximum(controller.u, controller.e, controller.u)", "maximum() takes 2 arguments, not 3"),   # not `out`
    ("max(controller.u, 1)", "max() takes 1 argument, not 2"),
    ("where(controller.u > 0)", "where() takes 3 arguments, not 1"),
]

INFINITE = [   # overflow in float64 semantics: inf, never a giant integer
    "max(controller.u) * 10.0 ** 400",
    "10 ** 308 * 10",
    "max(exp(exp(exp(controller.u * 1000))))",
    "max(controller.u) ** 999 * 1e300 ** 2",
    "sum(controller.e ** 1000 * 1e300 * 1e300)",
    "integral(exp(controller.u * 1e6))",
]


@pytest.mark.parametrize("expr, words", REFUSED)
def test_hostile_expressions_are_refused_at_parse_time_naming_the_metric(expr, words):
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="metric 'e_max'") as err:
        compile_metric(Metric("e_max", expr))
    assert words in str(err.value)
    assert len(str(err.value)) < 400         # quotes the start of the expression, not all of it
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize("expr", INFINITE)
def test_overflow_gives_inf_quickly(expr):
    t0 = time.perf_counter()
    assert compile_metric(Metric("e_max", expr)).evaluate(DATA) == math.inf
    assert time.perf_counter() - t0 < 5.0


def test_the_bounds_leave_ordinary_expressions_alone():
    ev = lambda e: compile_metric(Metric("m", e)).evaluate(DATA)   # noqa: E731
    assert ev("max(abs(controller.u)) ** 2") == pytest.approx(np.sin(1.0) ** 2, rel=1e-15)
    assert ev(f"2 ** {MAX_EXPONENT:g}") == pytest.approx(2.0 ** MAX_EXPONENT)
    assert ev("7 // 2 + 7 % 2") == 4.0
    assert type(ev("2 ** 10")) is float
    assert ev("abs(" * (MAX_DEPTH - 2) + "max(controller.u)" + ")" * (MAX_DEPTH - 2)) == pytest.approx(np.sin(1.0))
    assert ev("+".join(["1"] * 90)) == 90.0
    assert MAX_LENGTH >= 1000


def test_cli_sweep_with_a_hostile_metric_exits_2_at_once_naming_it(tmp_path, capsys):
    sweep = tmp_path / "hostile.toml"
    sweep.write_text(f'scenario = "{LAG.as_posix()}"\n[grid]\n"lag.K" = [1.0, 2.0]\n'
                     '[metrics]\ne_max = "max(lag.y) * 9**9**9"\n')
    t0 = time.perf_counter()
    assert main(["sweep", str(sweep), "-o", str(tmp_path / "out"), "--workers", "1", "--quiet"]) == 2
    assert time.perf_counter() - t0 < 30.0
    err = capsys.readouterr().err
    assert "[metrics] e_max" in err and "exponent" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
