"""The FMI 3.0 hybrid co-simulation test FMUs (tests/fmus/ball_cs, switch_source, switch_consumer), driven through
fmpy alone (no cosim master): event mode, early return and intermediate update as the standard defines them,
against the exact solutions.

ball_cs: h' = v, v' = -g, v -> -e v at h = 0, resting below v_min: bounce k at
t1 = sqrt(2 h0 / g), t(k+1) = t(k) + 2 e^k v1 / g (v1 = g t1), while e^k v1 >= v_min.
"""
from __future__ import annotations

import math

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback
from fmpy.validation import validate_fmu

G, E, H0, V_MIN = 9.81, 0.7, 1.0, 0.1


def exact_bounces() -> list[float]:
    t = math.sqrt(2 * H0 / G)
    times, v = [t], G * t * E
    while v >= V_MIN:
        t += 2 * v / G
        times.append(t)
        v *= E
    return times


def exact_height(t: float) -> float:
    times = exact_bounces()
    if t < times[0]:
        return H0 - G * t * t / 2
    k = max(i for i, tb in enumerate(times) if tb <= t)
    if k == len(times) - 1:
        return 0.0
    v, s = G * times[0] * E ** (k + 1), t - times[k]
    return v * s - G * s * s / 2


class Instance:
    """One fmpy co-simulation instance of a test FMU, its variables by name."""

    def __init__(self, path, event_mode: bool, early_return: bool, intermediate=None) -> None:
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="i")
        self.fmu.instantiate(eventModeUsed=event_mode, earlyReturnAllowed=early_return,
                             intermediateUpdate=intermediate)
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def float(self, name: str) -> float:
        return self.fmu.getFloat64([self.vr[name]])[0]

    def int(self, name: str) -> int:
        return self.fmu.getInt32([self.vr[name]])[0]

    def event_iteration(self) -> tuple:
        """fmi3UpdateDiscreteStates until no new discrete states; its last result."""
        while True:
            result = self.fmu.updateDiscreteStates()
            if not result[0]:
                return result

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        self.fmu.freeLibrary()


@pytest.fixture(scope="module")
def fmus(build_test_fmu):
    return {n: build_test_fmu(n, "3.0") for n in ("ball_cs", "switch_source", "switch_consumer")}


def test_the_fmus_validate_and_declare_event_mode(fmus):
    for path in fmus.values():
        assert validate_fmu(str(path)) == []
        cs = read_model_description(str(path)).coSimulation
        assert cs.hasEventMode and cs.providesIntermediateUpdate and cs.mightReturnEarlyFromDoStep
        assert cs.canReturnEarlyAfterIntermediateUpdate


@pytest.mark.parametrize("step", [0.1, 0.037, 1.0])
def test_ball_returns_early_at_each_bounce_exactly(fmus, step):
    """eventModeUsed and earlyReturnAllowed: fmi3DoStep stops at each bounce with eventHandlingNeeded; the bounce
    times are exact to 1e-12 s at any communication step."""
    ball = Instance(fmus["ball_cs"], event_mode=True, early_return=True)
    assert ball.event_iteration()[4] is False    # the initial event: no time event
    ball.fmu.enterStepMode()
    t, found = 0.0, []
    while t < 3.0 - 1e-12:
        event, terminate, early, last = ball.fmu.doStep(t, min(step, 3.0 - t))
        assert early == (last < min(t + step, 3.0)) and not terminate
        t = last
        if event:
            assert ball.float("h") == pytest.approx(0.0, abs=1e-12) and ball.float("v") < 0
            ball.fmu.enterEventMode()
            ball.event_iteration()
            ball.fmu.enterStepMode()
            found.append(t)
            assert ball.float("last_bounce") == t
    assert len(found) == len(exact_bounces()) == ball.int("bounces") == 11
    assert max(abs(a - b) for a, b in zip(found, exact_bounces())) < 1e-12
    ball.close()


@pytest.mark.parametrize("event_mode", [False, True])
def test_ball_handles_its_bounces_inside_the_step_without_early_return(fmus, event_mode):
    """eventModeUsed = false (the FMU handles every event) or eventModeUsed without earlyReturnAllowed (events
    inside a step are handled there, one at the step's end is left to event mode): the same exact bounces and
    heights on the communication grid."""
    ball = Instance(fmus["ball_cs"], event_mode=event_mode, early_return=False)
    if event_mode:
        ball.event_iteration()
        ball.fmu.enterStepMode()
    for k in range(30):
        event, _, early, last = ball.fmu.doStep(k * 0.1, 0.1)
        assert not early and last == pytest.approx((k + 1) * 0.1, abs=1e-15)
        if event:
            ball.fmu.enterEventMode()
            ball.event_iteration()
            ball.fmu.enterStepMode()
        passed = [tb for tb in exact_bounces() if tb <= last]
        assert ball.int("bounces") == len(passed)
        if passed:
            assert ball.float("last_bounce") == pytest.approx(passed[-1], abs=1e-12)
        assert ball.float("h") == pytest.approx(exact_height(last), abs=1e-9)
    assert ball.int("bounces") == 11
    ball.close()


def test_switch_announces_its_time_event_and_returns_early_there(fmus):
    source = Instance(fmus["switch_source"], event_mode=True, early_return=True)
    *_, next_defined, next_time = source.event_iteration()
    assert next_defined and next_time == 0.35 and source.float("y") == 1.0
    source.fmu.enterStepMode()
    assert source.fmu.doStep(0.0, 0.3) == (False, False, False, pytest.approx(0.3))
    event, _, early, last = source.fmu.doStep(0.3, 0.1)
    assert event and early and last == 0.35 and source.float("y") == 1.0   # before the event
    source.fmu.enterEventMode()
    *_, next_defined, _ = source.event_iteration()
    assert source.float("y") == 3.0 and not next_defined
    source.close()


def test_consumer_sees_an_input_change_in_event_mode(fmus):
    consumer = Instance(fmus["switch_consumer"], event_mode=True, early_return=True)
    consumer.event_iteration()
    consumer.fmu.enterStepMode()
    consumer.fmu.setFloat64([consumer.vr["u"]], [1.0])
    consumer.fmu.doStep(0.0, 0.35)
    consumer.fmu.enterEventMode()
    consumer.fmu.setFloat64([consumer.vr["u"]], [3.0])
    consumer.event_iteration()
    consumer.fmu.enterStepMode()
    consumer.fmu.doStep(0.35, 0.65)
    assert consumer.int("changes") == 1 and consumer.float("t_change") == 0.35   # only event mode counts
    assert consumer.float("x") == pytest.approx(0.35 + 3.0 * 0.65, abs=1e-14)
    consumer.close()


def test_intermediate_update_can_ask_for_an_early_return(fmus):
    """The FMU calls intermediateUpdate at each internal sub-step's end (max_substep 5 ms); an early-return request
    there ends fmi3DoStep at that time."""
    calls = []

    def update(env, time, set_requested, get_allowed, step_finished, can_return_early, requested, when):
        calls.append((time, bool(step_finished), bool(can_return_early)))
        if time >= 0.02 - 1e-12:
            requested[0] = True
            when[0] = time

    callback = fmi3IntermediateUpdateCallback(update)
    ball = Instance(fmus["ball_cs"], event_mode=True, early_return=True, intermediate=callback)
    ball.event_iteration()
    ball.fmu.enterStepMode()
    event, _, early, last = ball.fmu.doStep(0.0, 0.1)
    assert not event and early and last == pytest.approx(0.02, abs=1e-15)
    assert [round(c[0], 12) for c in calls] == [0.005, 0.01, 0.015, 0.02] and all(c[1] and c[2] for c in calls)
    assert ball.float("h") == pytest.approx(H0 - G * 0.02 ** 2 / 2, abs=1e-14)
    ball.close()


def test_an_early_return_request_for_a_later_time_integrates_up_to_it(fmus):
    """earlyReturnTime later than the intermediateUpdateTime: the FMU integrates up to it and returns there (the
    standard: "the FMU may integrate up to the time instant earlyReturnTime")."""
    def update(env, time, set_requested, get_allowed, step_finished, can_return_early, requested, when):
        requested[0] = True
        when[0] = 0.0123

    callback = fmi3IntermediateUpdateCallback(update)
    ball = Instance(fmus["ball_cs"], event_mode=True, early_return=True, intermediate=callback)
    ball.event_iteration()
    ball.fmu.enterStepMode()
    event, _, early, last = ball.fmu.doStep(0.0, 0.1)
    assert not event and early and last == pytest.approx(0.0123, abs=1e-15)
    assert ball.float("h") == pytest.approx(H0 - G * 0.0123 ** 2 / 2, abs=1e-14)
    ball.close()


def test_builder_refuses_co_simulation_events_without_events(tmp_path):
    from cosim.core.errors import ConfigError
    from fmus.modeldescription import load_model

    (tmp_path / "model.toml").write_text('[model]\nname = "m"\nco_simulation_events = true\n'
                                         '[[variables]]\nname = "y"\ncausality = "output"\nstart = 0.0\n')
    with pytest.raises(ConfigError, match="co_simulation_events = true needs events = true"):
        load_model(tmp_path)
