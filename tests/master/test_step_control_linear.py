"""Step-size control on a linear feedback pair of FMUs against scipy.linalg.expm.

x1' = -a1 x1 + b1 u1, u1 = -x2 and x2' = -a2 x2 + b2 u2, u2 = x1, each half the test FMU tests/fmus/first_order_lag
(T y' = K u - y: T = 1/a, K = b/a; RK4 sub-steps of at most 0.2 ms, so its own error is far below the coupling's,
and its state saves and restores): a fast mode (a1 = 20 1/s) that dies out in the first 0.3 s and a slow one
that lasts the run. A fixed step must be small enough for the start everywhere; step
control takes small steps only while the coupling signals change fast.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from cosim.core.component import Capabilities
from cosim.core.errors import ConfigError
from cosim.core.experiment import Experiment
from cosim.core.python_component import PythonComponent
from cosim.core.step_control_settings import StepControl
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from patched_fmus import patch_model_description

A1, B1, A2, B2, STOP = 20.0, 5.0, 0.5, 1.0, 5.0
MATRIX = np.array([[-A1, -B1], [B2, -A2]])
FIXED_STEPS = (1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4)
P = {"T": 1 / A1, "K": B1 / A1, "y0": 1.0, "max_substep": 2e-4}
Q = {"T": 1 / A2, "K": B2 / A2, "y0": 0.0, "max_substep": 2e-4}


class Meter(PythonComponent):
    """Counts its steps and integrates its input: a Python state that a rejected step must not touch."""

    def __init__(self, name: str = "meter") -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("calls", "output", 0.0)
        self.declare("area", "output", 0.0)
        self.declare("scale", "parameter", 1.0)

    def do_step(self, t: float, h: float) -> None:
        self.calls += 1.0
        self.area += self.scale * self.u * h


def pair(fmu, version: str = "2.0", meter: bool = False, multiplier: int = 1) -> System:
    system = System()
    system.add(FMUComponent("p", fmu, parameters=P))
    system.add(FMUComponent("q", fmu, parameters=Q), multiplier)
    system.connect("q.y", "p.u", gain=-1.0)
    system.connect("p.y", "q.u")
    if meter:
        system.add(Meter())
        system.connect("p.y", "meter.u")
    return system


def exact(t: np.ndarray) -> np.ndarray:
    return np.array([scipy.linalg.expm(MATRIX * tk) @ [1.0, 0.0] for tk in t])


def max_error(df) -> float:
    return float(np.abs(df[["p.y", "q.y"]].to_numpy() - exact(df["time"].to_numpy())).max())


def run(system: System, step: float = 1e-3, algorithm: str = "jacobi", **kw) -> tuple[Execution, object]:
    ex = Execution(system, Experiment(stop=STOP, step=step, algorithm=algorithm, **kw))
    return ex, ex.run()


@pytest.fixture(scope="module")
def fmu(build_test_fmu):
    return build_test_fmu("first_order_lag")


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_meets_its_tolerance_with_fewer_steps_than_the_fixed_step(fmu, algorithm: str) -> None:
    tol = 1e-3
    ex, df = run(pair(fmu), algorithm=algorithm, step_control=StepControl(tolerance=tol, max_step=0.5))
    loop = ex.algorithm.loop
    err = max_error(df)
    assert err < tol, err                                   # the global error stays below the tolerance
    taken = loop.accepted + loop.rejected
    reached = None
    for h in FIXED_STEPS:                                   # the largest fixed step as accurate as step control
        fixed_ex, fixed = run(pair(fmu), step=h, algorithm=algorithm)
        if max_error(fixed) <= err:
            reached = fixed_ex.result.steps
            break
    assert reached is not None
    assert taken * 5 < reached, (taken, reached)            # measured: 615 steps against 10000 (Jacobi)
    assert loop.smallest < 2e-3 < 0.1 < loop.largest        # small steps in the transient, large ones later


def test_tighter_tolerance_smaller_error(fmu) -> None:
    errors = [max_error(run(pair(fmu), step_control=StepControl(tolerance=tol, max_step=0.5))[1])
              for tol in (1e-2, 1e-3, 1e-4)]
    assert errors[0] > 3 * errors[1] > 9 * errors[2]


def test_fmi3_pair_gives_the_fmi2_result(fmu, build_test_fmu) -> None:
    control = StepControl(tolerance=1e-3, max_step=0.5)
    df2 = run(pair(fmu), step_control=control)[1]
    df3 = run(pair(build_test_fmu("first_order_lag", "3.0")), step_control=control)[1]
    np.testing.assert_array_equal(df2.to_numpy(), df3.to_numpy())


def test_rows_at_accepted_times_and_deterministic_csv(fmu, tmp_path) -> None:
    control = StepControl(tolerance=1e-3, min_step=1e-5, max_step=0.25)
    texts = []
    for i in range(2):
        csv = tmp_path / f"run{i}.csv"
        ex = Execution(pair(fmu), Experiment(stop=STOP, step=1e-3, step_control=control), csv=csv)
        ex.execute()
        texts.append(csv.read_bytes())
    assert texts[0] == texts[1]
    lines = texts[0].decode().splitlines()
    times = [float(line.split(",")[0]) for line in lines[1:]]
    assert len(times) == ex.algorithm.loop.accepted + 1 == ex.result.rows
    assert times[0] == 0.0 and lines[-1].split(",")[0] == "5"          # the last row at the stop time exactly
    steps = np.diff(times)
    assert (steps > 0).all() and steps.max() <= 0.25 * (1 + 1e-9)
    assert any(n.startswith("step control (error, tolerance 0.001): ") and "rejected" in n
               for n in ex.result.notes)


def test_a_rejected_step_leaves_no_trace(fmu) -> None:
    """Run with rejections, then replay the accepted steps alone on fresh components: the same values; the
    Python meter counted only accepted steps and integrated only over them."""
    control = StepControl(tolerance=1e-3, min_step=1e-6, max_step=0.5)
    ex, df = run(pair(fmu, meter=True), step=0.05, step_control=control)   # 50 ms first: rejected at once
    loop = ex.algorithm.loop
    assert loop.rejected > 0
    assert df["meter.calls"].iloc[-1] == loop.accepted
    t = df["time"].to_numpy()
    replay = Execution(pair(fmu, meter=True), Experiment(stop=STOP, step=0.05, algorithm="jacobi",
                                                         step_control=control))
    replay.initialize()
    try:
        slots = [replay.algorithm.slots[s] for s in (("p", "y"), ("q", "y"), ("meter", "area"))]
        rows = []
        for t0, t1 in zip(t[:-1], t[1:]):
            replay.algorithm.loop.step(float(t0), float(t1 - t0))
            rows.append([b[j] for b, j in slots])
    finally:
        replay.finish()
    np.testing.assert_allclose(np.array(rows), df[["p.y", "q.y", "meter.area"]].to_numpy()[1:], rtol=1e-12,
                               atol=1e-15)


def test_sample_instants_are_break_points(fmu) -> None:
    """q with step_multiplier 5 samples every 5 ms: every instant is an accepted time, and q steps exactly 5 ms."""
    calls = []

    class Probe(FMUComponent):
        def stepper(self):
            inner = super().stepper()
            inner = getattr(inner, "call", inner)

            def step(t, h):
                calls.append((t, h))
                inner(t, h)
            return step

    system = System()
    system.add(FMUComponent("p", fmu, parameters=P))
    system.add(Probe("q", fmu, parameters=Q), 5)
    system.connect("q.y", "p.u", gain=-1.0)
    system.connect("p.y", "q.u")
    ex = Execution(system, Experiment(stop=0.5, step=1e-3, step_control=StepControl(tolerance=1e-3, max_step=0.1)))
    df = ex.run()
    times = df["time"].to_numpy()
    instants = np.arange(0, 101) * 5e-3
    assert all(np.isclose(times, s, rtol=0, atol=1e-12).any() for s in instants)
    assert [h for _, h in calls] == [5e-3] * 100
    assert np.allclose([t for t, _ in calls], instants[:-1], rtol=0, atol=1e-12)


def test_events_are_break_points(fmu) -> None:
    from cosim.master.manipulators import Event

    ex = Execution(pair(fmu, meter=True), Experiment(stop=1.0, step=1e-3, step_control=StepControl(max_step=0.5)),
                   events=[Event(time=0.777, values={"meter.scale": 0.0}, where="event")])
    df = ex.run()
    at = np.flatnonzero(np.isclose(df["time"], 0.777, rtol=0, atol=1e-12))
    assert len(at) == 1
    area = df["meter.area"].to_numpy()
    assert area[at[0] - 1] != area[at[0]] == area[-1]      # nothing added after the event


def _patched(fmu, tmp_path, old: bytes, new: bytes):
    return patch_model_description(fmu, tmp_path / "patched.fmu", lambda d: d.replace(old, new))


def test_refuses_a_component_without_state(fmu, tmp_path) -> None:
    stateless = _patched(fmu, tmp_path, b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
    system = pair(fmu)
    system.add(FMUComponent("stuck", stateless))
    ex = Execution(system, Experiment(stop=1.0, step=1e-3, step_control=StepControl()))
    with pytest.raises(ConfigError, match=r"step_control.*rollback.*'stuck' cannot"):
        ex.validate()


def test_refuses_a_component_with_a_fixed_step_unless_it_is_sampled(fmu, tmp_path) -> None:
    fixed = _patched(fmu, tmp_path, b'canHandleVariableCommunicationStepSize="true"',
                     b'canHandleVariableCommunicationStepSize="false"')
    ex = Execution(pair(fixed), Experiment(stop=1.0, step=1e-3, step_control=StepControl()))
    with pytest.raises(ConfigError, match=r"'p', 'q' cannot handle variable steps.*step_multiplier"):
        ex.validate()
    system = System()
    system.add(FMUComponent("p", fmu, parameters=P))
    system.add(FMUComponent("q", fixed, parameters=Q), 2)   # a sample time: accepted
    system.connect("q.y", "p.u", gain=-1.0)
    system.connect("p.y", "q.u")
    Execution(system, Experiment(stop=1.0, step=1e-3, step_control=StepControl())).validate()


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_linear_inputs_with_fewer_steps_than_the_fixed_step(fmu, algorithm: str) -> None:
    """input_approximation = "linear": slopes over the variable steps, a second-order estimate; measured 71 steps
    (Jacobi) against 1000 for the fixed step of the same accuracy (5 ms)."""
    ex, df = run(pair(fmu), algorithm=algorithm, input_approximation="linear",
                 step_control=StepControl(tolerance=1e-3, max_step=0.5))
    loop = ex.algorithm.loop
    err = max_error(df)
    assert err < 1e-3
    zoh = run(pair(fmu), algorithm=algorithm, step_control=StepControl(tolerance=1e-3, max_step=0.5))[0]
    assert (loop.accepted + loop.rejected) * 5 < zoh.algorithm.loop.accepted
    fixed = [run(pair(fmu), step=h, algorithm=algorithm, input_approximation="linear") for h in (1e-2, 5e-3, 2e-3)]
    reached = next(f.result.steps for f, d in fixed if max_error(d) <= err)
    assert (loop.accepted + loop.rejected) * 5 < reached, (loop.accepted + loop.rejected, reached)


def test_refuses_linear_inputs_at_a_sample_time(fmu) -> None:
    ex = Execution(pair(fmu, multiplier=2), Experiment(stop=1.0, step=1e-3, input_approximation="linear",
                                                       step_control=StepControl()))
    with pytest.raises(ConfigError, match=r"'linear' on a connection into or from a component with a fixed sample "
                                          r"time \('p', 'q'\).*'zoh'"):
        ex.validate()


class Stateless(Meter):
    capabilities = Capabilities(can_get_set_state=False)


def test_refuses_a_python_component_without_state(fmu) -> None:
    system = pair(fmu)
    system.add(Stateless("meter"))
    system.connect("p.y", "meter.u")
    with pytest.raises(ConfigError, match="'meter' cannot"):
        Execution(system, Experiment(stop=1.0, step=1e-3, step_control=StepControl())).validate()


def test_energy_method_on_the_bond(fmu) -> None:
    """The pair as a power bond (p.y an effort, q.y a flow; u1 = -q.y through gain -1): the energy residual
    drives the step, the error falls with the tolerance and every component is rolled back on rejection."""
    errors = []
    for tol in (1e-3, 1e-5):
        control = StepControl(tolerance=tol, max_step=0.5, method="energy", bonds=(("p.y", "q.y"),))
        ex, df = run(pair(fmu, meter=True), step=0.05, step_control=control)
        assert df["meter.calls"].iloc[-1] == ex.algorithm.loop.accepted
        errors.append(max_error(df))
    assert errors[1] < 0.2 * errors[0]
    assert math.isclose(df["time"].iloc[-1], STOP, rel_tol=0, abs_tol=0)


def test_bond_errors_name_the_bond(fmu) -> None:
    for bonds, message in [((("p.y", "meter.calls"),), r"no meter.calls -> p"),
                           ((("p.u", "q.y"),), r"p.u is not an output"),
                           ((("x.y", "q.y"),), r"no component 'x'")]:
        control = StepControl(method="energy", bonds=bonds)
        with pytest.raises(ConfigError, match=r"bonds \[.*" + message):
            Execution(pair(fmu, meter=True), Experiment(stop=1.0, step=1e-3, step_control=control)).validate()
