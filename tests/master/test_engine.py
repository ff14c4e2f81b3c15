"""The master algorithm against closed-form discrete recurrences and analytic solutions."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.master.algorithm import Experiment
from cosim.core.errors import ComponentError
from cosim.master.execution import Execution
from cosim.core.graph import stepping_order
from cosim.master.manipulators import Event
from cosim.core.system import System
from cosim.master.simulation import simulate
from pycomps import Clock, Constant, ExactLag, Faulty, Gain, Integrator, StepLog

TA, KA, TB, KB = 0.5, 1.0, 0.2, -1.0


def lag_loop(algorithm: str, h: float, stop: float = 2.0):
    system = System()
    a = system.add(ExactLag("a"))
    b = system.add(ExactLag("b"))
    a.set({"T": TA, "K": KA, "y0": 1.0})
    b.set({"T": TB, "K": KB})
    system.connect("b.y", "a.u")
    system.connect("a.y", "b.u")
    return simulate(system, 0.0, stop, h, algorithm)


def lag_loop_recurrence(algorithm: str, h: float, n: int) -> np.ndarray:
    ea, eb = math.exp(-h / TA), math.exp(-h / TB)
    a, b = 1.0, 0.0
    out = [(a, b)]
    for _ in range(n):
        a_new = KA * b + (a - KA * b) * ea
        b_in = a_new if algorithm == "gauss-seidel" else a
        b = KB * b_in + (b - KB * b_in) * eb
        a = a_new
        out.append((a, b))
    return np.array(out)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_loop_follows_its_discrete_recurrence(algorithm):
    df = lag_loop(algorithm, 1e-2)
    ref = lag_loop_recurrence(algorithm, 1e-2, 200)
    np.testing.assert_allclose(df[["a.y", "b.y"]].to_numpy(), ref, rtol=0, atol=1e-12)


def test_jacobi_and_gauss_seidel_differ_but_both_converge_at_first_order():
    A = np.array([[-1 / TA, KA / TA], [KB / TB, -1 / TB]])
    exact = expm(A * 2.0) @ np.array([1.0, 0.0])
    for algorithm in ("gauss-seidel", "jacobi"):
        errors = [np.abs(lag_loop(algorithm, h).iloc[-1][["a.y", "b.y"]].to_numpy() - exact).max()
                  for h in (4e-3, 2e-3, 1e-3)]
        orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
        assert all(0.9 < p < 1.1 for p in orders), (algorithm, errors, orders)
    gs, jac = lag_loop("gauss-seidel", 1e-2), lag_loop("jacobi", 1e-2)
    assert np.abs(gs["b.y"] - jac["b.y"]).max() > 1e-4


def test_dahlquist_loop_is_explicit_euler():
    lam, h = -3.0, 1e-3
    system = System()
    integ = system.add(Integrator("x"))
    gain = system.add(Gain("lam"))
    integ.set({"y0": 1.0})
    gain.set({"k": lam})
    system.connect("lam.y", "x.u")
    system.connect("x.y", "lam.u")
    df = simulate(system, 0.0, 1.0, h)
    k = np.arange(len(df))
    np.testing.assert_allclose(df["x.y"], (1 + lam * h) ** k, rtol=1e-12)
    assert abs(df["x.y"].iloc[-1] - math.exp(lam)) < 2 * abs(lam) ** 2 * h


def test_time_grid_is_an_integer_count_without_drift():
    system = System()
    system.add(Clock("c"))
    df = simulate(system, 0.0, 10.0, 1e-3)
    assert len(df) == 10001
    np.testing.assert_array_equal(df["time"].to_numpy(), np.arange(10001) * 1e-3)
    assert df["c.y"].iloc[-1] == 10.0


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_multirate_steps_every_n_and_holds_inputs(algorithm):
    h, n = 1e-3, 4
    system = System()
    system.add(Clock("clock"))
    slow = system.add(StepLog("slow"), step_multiplier=n)
    system.connect("clock.y", "slow.u")
    simulate(system, 0.0, 0.02, h, algorithm)
    times = [t for t, _, _ in slow.log]
    np.testing.assert_allclose(times, np.arange(0, 0.02, n * h), atol=1e-15)
    assert all(step == pytest.approx(n * h) for _, step, _ in slow.log)
    # Gauss-Seidel: the clock has already stepped to t + h; Jacobi: the slow component sees t.
    lag = h if algorithm == "gauss-seidel" else 0.0
    np.testing.assert_allclose([u for _, _, u in slow.log], np.array(times) + lag, atol=1e-15)


def test_gauss_seidel_orders_upstream_first_and_pins_cycles():
    order, cycles = stepping_order(["c", "b", "a"], [("a", "b"), ("b", "c")])
    assert order == ["a", "b", "c"] and cycles == []
    order, cycles = stepping_order(["p", "q", "r"], [("p", "q"), ("q", "p"), ("r", "p")], pinned=["q", "p"])
    assert order == ["r", "q", "p"] and cycles == [["q", "p"]]


def test_events_set_and_ramp_between_steps():
    system = System()
    system.add(Constant("k"))
    events = [Event(time=0.3, values={"k.value": 5.0}), Event(time=0.5, values={"k.value": 7.0}, duration=0.1)]
    df = Execution(system, Experiment(0.0, 1.0, 1e-2), events=events).run()
    y = dict(zip(np.round(df["time"], 6), df["k.y"]))
    assert y[0.29] == 1.0 and y[0.31] == 5.0
    # a ramp value holds over each step: the output at 0.55 s comes from the value at 0.54 s
    assert y[0.55] == pytest.approx(5.0 + 2.0 * 4 / 10)
    assert y[0.7] == 7.0


def test_recorder_every_kth_step():
    system = System()
    system.add(Clock("c"))
    df = Execution(system, Experiment(0.0, 1.0, 1e-3), every=10).run()
    np.testing.assert_allclose(df["time"], np.arange(101) * 1e-2, atol=1e-12)


@pytest.mark.parametrize("mode,needle", [(0, "raised RuntimeError: the model diverged"), (1, "y = nan"), (2, "y = inf")])
def test_failure_names_component_and_time_and_keeps_rows(tmp_path, mode, needle):
    system = System()
    system.add(Clock("c"))
    bad = system.add(Faulty("bad"))
    bad.set({"mode": mode, "fail_time": 0.5})
    csv = tmp_path / "run.csv"
    with pytest.raises(ComponentError) as err:
        Execution(system, Experiment(0.0, 2.0, 1e-3), csv=csv, chunk_rows=64).execute()
    msg = str(err.value)
    assert "'bad'" in msg and needle in msg and "t = 0.5 s" in msg
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert rows.shape[0] == 501 and rows[-1, 0] == pytest.approx(0.5)
    assert np.isfinite(rows).all()
