"""The model-exchange integrator (cosim.fmi.model_exchange, cosim.fmi.me_solvers) against exact solutions, FMI 2.0
and 3.0, at several communication steps: the error follows the tolerance, not the number of steps.

Test FMUs (tests/fmus): dahlquist (x' = lambda x), van_der_pol, bouncing_ball (state events, re-initialised
velocity), timed_decay (a time event), state_space (x' = A x + B u, y = x).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from cosim.core.experiment import Experiment
from cosim.core.step_control_settings import StepControl
from cosim.core.system import System
from cosim.fmi.model_exchange import MEComponent, solver_name
from cosim.master.execution import Execution
from cosim.master.manipulators import Event
from cosim.master.simulation import simulate

VERSIONS = ["2.0", "3.0"]
STEPS = (1e-3, 1e-2, 1e-1)


def run_alone(comp: MEComponent, stop: float, step: float):
    system = System()
    system.add(comp)
    return simulate(system, 0.0, stop, step)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("solver", ["CVODE:BDF", "CVODE:Adams", "LSODA"])
def test_dahlquist_error_follows_the_tolerance_not_the_step(me_only, version, solver):
    """x' = -x to 10 s: the relative error at the end is the same at 1 ms, 10 ms and 100 ms communication steps
    (one integrator for the run: its steps do not depend on the communication step), within a few rtol (the
    integrator's local tolerance is a tenth of rtol: at rtol itself CVODE BDF ended 130 rtol off at 1e-9) and
    falls in proportion to rtol."""
    path = me_only("dahlquist", version)
    worst = {}
    for rtol in (1e-6, 1e-9):
        errors, steps = [], []
        for h in STEPS:
            comp = MEComponent("d", path, solver=solver, rtol=rtol)
            df = run_alone(comp, 10.0, h)
            errors.append(abs(df["d.x"].iloc[-1] / math.exp(-10.0) - 1.0))
            steps.append(comp.statistics["steps"])
        assert max(errors) < 30 * rtol, (rtol, errors)
        assert errors[0] < 3 * errors[-1] + rtol, errors    # restarted each step, 1 ms was 20x worse than 0.1 s
        assert max(steps) < 1.5 * min(steps), steps
        worst[rtol] = max(errors)
    assert worst[1e-6] < 1e-5    # the target at 1 ms, rtol 1e-6
    assert worst[1e-9] < worst[1e-6] / 100, worst   # 1000 times tighter: at least 100 times closer


@pytest.mark.parametrize("version", VERSIONS)
def test_van_der_pol_matches_a_tight_reference(me_only, version):
    """Van der Pol (mu = 1) to 10 s against solve_ivp at rtol 1e-12: within 1e-4 at rtol 1e-6, 1e-6 at 1e-9."""
    ref = solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0, 10), [2.0, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    for rtol, bound in ((1e-6, 1e-4), (1e-9, 1e-6)):
        for h in (1e-3, 1e-1):
            df = run_alone(MEComponent("v", me_only("van_der_pol", version), rtol=rtol), 10.0, h)
            exact = ref.sol(df["time"].to_numpy()).T
            error = np.abs(df[["v.x0", "v.x1"]].to_numpy() - exact).max()
            assert error < bound, (rtol, h, error)


def bounce_times(h0: float = 1.0, g: float = 9.81, e: float = 0.7, v_min: float = 0.1) -> list[float]:
    """Exact bounce times of the ball dropped from h0 at rest, until its rebound is slower than v_min."""
    v, t, times = math.sqrt(2 * g * h0), math.sqrt(2 * h0 / g), []
    while True:
        times.append(t)
        v *= e
        if v < v_min:
            return times
        t += 2 * v / g


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("solver", ["CVODE:BDF", "LSODA"])
@pytest.mark.parametrize("step", [1e-3, 1e-1])
def test_bouncing_ball_bounces_at_the_exact_times(me_only, version, solver, step):
    """State events found by root finding (CVODE) or bisection (scipy) at the exact bounce times to 1e-6 s, the
    height between bounces on the exact parabola, the ball at rest after the last one."""
    comp = MEComponent("b", me_only("bouncing_ball", version), solver=solver)
    df = run_alone(comp, 3.0, step)
    exact = bounce_times()
    found = [t for t, kind in comp.event_log if kind == "state"]
    assert len(found) == len(exact) == 11 and df["b.bounces"].iloc[-1] == 11
    np.testing.assert_allclose(found, exact, rtol=0, atol=1e-6)
    t = df["time"].to_numpy()
    k = np.searchsorted(exact, t, side="right")           # bounces before t
    starts = np.concatenate([[0.0], exact])[k]
    v0 = np.concatenate([[0.0], math.sqrt(2 * 9.81) * 0.7 ** np.arange(1, 12)])[k]
    v0[k == 11] = 0.0
    height = np.where(k == 0, 1.0 - 0.5 * 9.81 * t ** 2,
                      np.where(k == 11, 0.0, v0 * (t - starts) - 0.5 * 9.81 * (t - starts) ** 2))
    np.testing.assert_allclose(df["b.h"], height, rtol=0, atol=1e-5)
    assert df["b.resting"].iloc[-1]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("step", [0.1, 0.025, 0.04])
def test_time_event_on_and_between_communication_points(me_only, version, me_path, step):
    """x' = -k x, k 1 -> 3 at the time event t = 0.5 s: exact either way; where the event is a communication
    point (steps 0.1 and 0.025) the row there has the value after the event (k = 3); at 0.04 it falls inside a
    step."""
    comp = MEComponent("d", me_only("timed_decay", version), rtol=1e-10)
    df = run_alone(comp, 2.0, step)
    t = df["time"].to_numpy()
    exact = np.where(t < 0.5, np.exp(-t), math.exp(-0.5) * np.exp(-3.0 * (t - 0.5)))
    np.testing.assert_allclose(df["d.x"], exact, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(df["d.k"], np.where(t < 0.5 - 1e-9, 1.0, 3.0))
    assert comp.events["time"] == 1 and comp.event_log[0][0] == pytest.approx(0.5, abs=1e-15)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("step, when", [(0.1, 0.4), (0.04, 0.36)])
def test_step_event_at_the_first_communication_point_it_is_asked_at(me_only, version, me_path, step, when):
    """timed_decay asks for event mode from completedIntegratorStep from t_step = 0.33 s on: the wrapper calls it
    at every communication point, so the step event is handled at the first point from 0.33 s, once; the time
    event at 0.5 s and the solution are unchanged."""
    comp = MEComponent("d", me_only("timed_decay", version), parameters={"t_step": 0.33}, rtol=1e-10)
    df = run_alone(comp, 2.0, step)
    assert [kind for _, kind in comp.event_log] == ["step", "time"]
    assert comp.event_log[0][0] == pytest.approx(when, abs=1e-12)
    t = df["time"].to_numpy()
    np.testing.assert_array_equal(df["d.stepped"], t >= when - 1e-9)
    exact = np.where(t < 0.5, np.exp(-t), math.exp(-0.5) * np.exp(-3.0 * (t - 0.5)))
    np.testing.assert_allclose(df["d.x"], exact, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_value_set_between_steps_restarts_the_integrator(me_only, version, me_path):
    """state_space with nothing connected runs past communication points; an input set at t = 1 s (as an
    [[events]] action does) restarts it there: x1 = 1 - exp(-(t - 1)) after, not a history computed with u = 0."""
    comp = MEComponent("s", me_only("state_space", version), rtol=1e-10)
    system = System()
    system.add(comp)
    df = Execution(system, Experiment(stop=2.0, step=0.1), events=[Event(1.0, {"s.u1": 1.0})]).run()
    t = df["time"].to_numpy()
    np.testing.assert_allclose(df["s.y1"], np.where(t <= 1.0 + 1e-9, 0.0, 1.0 - np.exp(-(t - 1.0))), atol=1e-8)


def feedback_pair(path, approx: str, rtol: float | None = None) -> System:
    """Two state_space FMUs (A = -I): x1' = -x1 + u1, u1 = -2 x2 + 1 and x2' = -x2 + u2, u2 = x1."""
    system = System()
    system.add(MEComponent("a", path, parameters={"x1_0": 1.0}, rtol=rtol), input_approximation=approx)
    system.add(MEComponent("b", path, rtol=rtol), input_approximation=approx)
    system.connect("b.y1", "a.u1", gain=-2.0, offset=1.0)
    system.connect("a.y1", "b.u1")
    return system


def feedback_exact(t: float) -> np.ndarray:
    m = np.zeros((3, 3))
    m[:2, :2] = [[-1.0, -2.0], [1.0, -1.0]]
    m[0, 2] = 1.0
    return (scipy.linalg.expm(m * t) @ [1.0, 0.0, 1.0])[:2]


@pytest.mark.parametrize("version", VERSIONS)
def test_step_control_on_a_model_exchange_feedback_pair(me_only, version, me_path):
    """Step control at tolerance 1e-5 with linear inputs (the wrapper interpolates them): fewer than 2,000
    steps for 5 s, within 1e-4 of expm; the integrators run 100 times tighter than the step tolerance."""
    system = feedback_pair(me_only("state_space", version), "linear")
    ex = Execution(system, Experiment(stop=5.0, step=1e-3, step_control=StepControl(tolerance=1e-5, min_step=1e-6,
                                                                                   max_step=0.5)))
    df = ex.run()
    assert system.component("a").rtol == pytest.approx(1e-7)
    note = next(n for n in ex.result.notes if n.startswith("step control"))
    accepted = int(note.split("): ")[1].split(" accepted")[0])
    assert accepted < 2000, note
    last = df.iloc[-1]
    assert np.abs(np.array([last["a.y1"], last["b.y1"]]) - feedback_exact(5.0)).max() < 1e-4
    assert "with held inputs" not in note


def test_step_control_notes_held_inputs_into_model_exchange(me_only):
    """Held, the inputs make the estimate the change of the coupling signal (steps of about tolerance / |dy/dt|):
    the summary says which model-exchange components could interpolate instead."""
    system = feedback_pair(me_only("state_space", "2.0"), "zoh")
    ex = Execution(system, Experiment(stop=0.01, step=1e-3, step_control=StepControl(tolerance=1e-5, min_step=1e-6,
                                                                                    max_step=0.5)))
    ex.run()
    note = next(n for n in ex.result.notes if n.startswith("step control"))
    assert ('model-exchange a, b with held inputs: input_approximation = "linear" lets the steps grow') in note


def test_step_control_error_follows_the_tolerance_held_and_linear(me_only):
    """The feedback pair for 5 s at tolerances 1e-3 and 1e-4: the largest error over the run against expm stays
    within 2 tolerances and above a tenth of one (the estimate neither loose nor wasteful) with held and with
    linear inputs. Held, the coupling is first order, so 10 times tighter costs 10 times the steps (76,000 at 1e-5:
    no estimate can do better for a hold whose error is h |dy/dt| over the run); linear, it is second order and
    costs sqrt(10) times (683 at 1e-5)."""
    path = me_only("state_space", "2.0")
    for approx, growth in (("zoh", (7.0, 14.0)), ("linear", (2.0, 5.0))):
        steps = []
        for tol in (1e-3, 1e-4):
            system = feedback_pair(path, approx)
            ex = Execution(system, Experiment(stop=5.0, step=1e-3, step_control=StepControl(
                tolerance=tol, min_step=1e-6, max_step=0.5)))
            df = ex.run()
            rows = df.iloc[::max(1, len(df) // 400)]
            exact = np.array([feedback_exact(t) for t in rows["time"]])
            error = np.abs(rows[["a.y1", "b.y1"]].to_numpy() - exact).max()
            assert 0.1 * tol < error < 2 * tol, (approx, tol, error)
            steps.append(ex.result.steps)
        assert growth[0] < steps[1] / steps[0] < growth[1], (approx, steps)


@pytest.mark.parametrize("version", VERSIONS)
def test_linear_inputs_converge_at_second_order(me_only, version, me_path):
    """The same pair at fixed steps: with interpolated inputs the coupling error falls as h^2, held as h (the
    integrators at rtol 1e-10, so that their error, a few rtol, is far below the coupling error)."""
    path = me_only("state_space", version)
    errors = {}
    for approx in ("linear", "zoh"):
        for h in (1e-2, 5e-3):
            system = feedback_pair(path, approx, rtol=1e-10)
            last = simulate(system, 0.0, 2.0, h, input_approximation=approx).iloc[-1]
            errors[approx, h] = np.abs(np.array([last["a.y1"], last["b.y1"]]) - feedback_exact(2.0)).max()
    assert errors["linear", 1e-2] / errors["linear", 5e-3] > 3.0, errors
    assert 1.6 < errors["zoh", 1e-2] / errors["zoh", 5e-3] < 2.5, errors
    assert errors["linear", 5e-3] < 0.1 * errors["zoh", 5e-3]


def test_event_tolerance_is_for_the_scipy_solvers_only(me_only):
    from cosim.core.errors import ConfigError

    path = me_only("bouncing_ball", "2.0")
    with pytest.raises(ConfigError, match="event_tolerance applies to the scipy solvers"):
        MEComponent("b", path, event_tolerance=1e-9)
    assert MEComponent("b", path, solver="LSODA", event_tolerance=1e-9).event_tolerance == 1e-9


def test_solver_names():
    assert [solver_name(n, "c") for n in ("cvode", "CVODE:adams", "scipy:lsoda", "rk45", "bdf")] == \
        ["CVODE:BDF", "CVODE:Adams", "LSODA", "RK45", "BDF"]


def test_cosim_run_says_how_each_model_exchange_component_is_integrated(build_test_fmu, tmp_path, capsys):
    from cosim.cli import main

    scenario = tmp_path / "ball.toml"
    fmu = build_test_fmu("bouncing_ball", "3.0")
    scenario.write_text(f'[experiment]\nstop = 0.5\nstep = 0.01\n[components.ball]\nfmu = "{fmu}"\n'
                        'solver = { method = "cvode:adams", rtol = 1e-7 }\n')
    assert main(["run", str(scenario), "-o", str(tmp_path / "out.csv")]) == 0
    assert ("note: model exchange ball: CVODE Adams (rtol 1e-07, atol 1e-10) for the whole run, its right-hand side "
            "and step in C (me_native.c), the step a NativeStep of the native kernel") in capsys.readouterr().out


@pytest.mark.parametrize("version", VERSIONS)
def test_iterative_coupling_restores_the_integrators(me_only, version, me_path):
    """The feedback pair iterated to consistency each step ([experiment.coupling]; every iteration restores both
    FMUs and restarts their integrators): the held inputs take the values at the step's end, so the run is the
    implicit map x1' = x1 e + (1 - e)(1 - 2 x2'), x2' = x2 e + (1 - e) x1' (e = exp(-h)), exact to 1e-8."""
    from cosim.core.coupling_settings import Coupling

    h = 0.05
    system = feedback_pair(me_only("state_space", version), "zoh")
    for comp in system.components:
        comp.rtol, comp.atol = 1e-11, 1e-14
    df = Execution(system, Experiment(stop=1.0, step=h, coupling=Coupling(tolerance=1e-12, max_iterations=100))).run()
    e, x = math.exp(-h), np.array([1.0, 0.0])
    step = np.linalg.inv(np.array([[1.0, 2 * (1 - e)], [-(1 - e), 1.0]]))
    expected = [x]
    for _ in range(20):
        x = step @ np.array([x[0] * e + (1 - e), x[1] * e])
        expected.append(x)
    np.testing.assert_allclose(df[["a.y1", "b.y1"]].to_numpy(), np.array(expected), rtol=0, atol=1e-8)


@pytest.mark.parametrize("version", VERSIONS)
def test_restoring_an_older_state_restarts_the_integrator_there(me_only, version, me_path):
    """Save at 0.2 s, go on to 1 s, restore: the integrator starts again at 0.2 s from the restored states and
    repeats the steps it took the first time (bit for bit: the first time started from the save, too)."""
    comp = MEComponent("v", me_only("van_der_pol", version))
    comp.instantiate()
    comp.setup(0.0, 2.0)
    comp.enter_initialization()
    comp.exit_initialization()
    comp.do_step(0.0, 0.2)
    state = comp.get_state()
    first = []
    for k in range(8):
        comp.do_step(0.2 + 0.1 * k, 0.1)
        first.append(comp.get(["x0", "x1"]))
    comp.set_state(state)
    again = []
    for k in range(3):
        comp.do_step(0.2 + 0.1 * k, 0.1)
        again.append(comp.get(["x0", "x1"]))
    assert again == first[:3]
    comp.free_state(state)
    comp.terminate()
    comp.free()
