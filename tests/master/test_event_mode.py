"""FMI 3.0 hybrid co-simulation in the master ([experiment] event_mode, cosim/master/events.py) with the test FMUs
ball_cs, switch_source and switch_consumer (tests/fmus), against exact solutions:

* switch_source's y steps from 1 to 3 at t_switch = 0.35 s (a time event it announces); switch_consumer integrates
  it, x' = u: x(t) = t before 0.35 s and 0.35 + 3 (t - 0.35) after, exact only if the change reaches the consumer
  at 0.35 s, not at the next communication point;
* ball_cs returns early at each bounce; the consumer integrates the ball's last_bounce (-1 before the first):
  rolled back and stepped to each bounce, its x is the exact integral of a piecewise constant signal.
"""
from __future__ import annotations

import textwrap

import pytest
from patched_fmus import patch_model_description

from cosim.cli import main
from cosim.formats.load import load_scenario

T_SWITCH = 0.35


def run(tmp_path, text: str):
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(text))
    execution = load_scenario(path).execution(csv=False)
    frame = execution.run()
    return frame, execution.result.notes


def exact_switch_x(t: float) -> float:
    return t if t <= T_SWITCH else T_SWITCH + 3.0 * (t - T_SWITCH)


@pytest.fixture(scope="module")
def fmus(build_test_fmu):
    return {n: build_test_fmu(n, "3.0") for n in ("ball_cs", "switch_source", "switch_consumer")}


def switch_scenario(fmus, step: float, algorithm: str, event_mode: bool) -> str:
    return f"""
        [experiment]
        stop = 1.0
        step = {step}
        algorithm = "{algorithm}"
        event_mode = {str(event_mode).lower()}
        [components.src]
        fmu = "{fmus['switch_source']}"
        [components.use]
        fmu = "{fmus['switch_consumer']}"
        [[connections]]
        from = "src.y"
        to = "use.u"
        """


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("step", [0.1, 0.25])
def test_a_time_event_reaches_the_consumer_when_it_happens(fmus, tmp_path, step, algorithm):
    frame, notes = run(tmp_path, switch_scenario(fmus, step, algorithm, True))
    assert list(frame["time"]) == pytest.approx([k * step for k in range(round(1 / step) + 1)])   # the grid is kept
    for t, x in zip(frame["time"], frame["use.x"]):
        assert x == pytest.approx(exact_switch_x(t), abs=1e-12)
    assert list(frame["use.changes"])[-1] == 1 and list(frame["use.t_change"])[-1] == T_SWITCH
    assert any("event mode (src, use): 1 event handled" in n for n in notes)
    assert "native stepping: off, event mode runs in the Python step" in notes


def test_without_event_mode_the_change_lands_on_the_grid(fmus, tmp_path):
    """The same system without event mode: the source handles its event inside the step [0.3, 0.4], and
    Gauss-Seidel hands the consumer the new value for that whole step: the switch seen from 0.3 s, not 0.35 s (and
    never counted: the consumer counts in event mode only)."""
    frame, _ = run(tmp_path, switch_scenario(fmus, 0.1, "gauss-seidel", False))
    final = frame.iloc[-1]
    assert final["use.x"] == pytest.approx(0.3 + 3.0 * 0.7, abs=1e-12)
    assert abs(final["use.x"] - exact_switch_x(1.0)) > 0.09   # 2 x 0.05 s too long at u = 1 instead of 3
    assert final["use.changes"] == 0


def exact_bounces() -> list[float]:
    from fmi.test_hybrid_fmus import exact_bounces as bounces
    return bounces()


def exact_integral_of_last_bounce(t: float) -> float:
    x, level, since = 0.0, -1.0, 0.0
    for tb in exact_bounces():
        if tb > t:
            break
        x += level * (tb - since)
        level, since = tb, tb
    return x + level * (t - since)


@pytest.mark.parametrize("step", [0.5, 0.1, 0.03])
def test_bounces_return_early_and_the_others_are_rolled_back_to_them(fmus, tmp_path, step):
    frame, notes = run(tmp_path, f"""
        [experiment]
        stop = 3.0
        step = {step}
        event_mode = true
        [components.ball]
        fmu = "{fmus['ball_cs']}"
        [components.use]
        fmu = "{fmus['switch_consumer']}"
        parameters = {{ u = -1.0 }}
        [[connections]]
        from = "ball.last_bounce"
        to = "use.u"
        """)
    bounces = exact_bounces()
    for t, n, last, x in zip(frame["time"], frame["ball.bounces"], frame["ball.last_bounce"], frame["use.x"]):
        passed = [tb for tb in bounces if tb <= t]
        assert n == len(passed)
        if passed:
            assert last == pytest.approx(passed[-1], abs=1e-9)
        assert x == pytest.approx(exact_integral_of_last_bounce(t), abs=1e-9)
    final = frame.iloc[-1]
    assert final["ball.bounces"] == final["use.changes"] == len(bounces) == 11
    assert any("event mode (ball, use): 11 events handled, early return allowed" in n for n in notes)


@pytest.mark.parametrize("on_its_own", [True, False])
def test_the_fmus_stepped_after_an_early_return_are_asked_to_return_there_too(fmus, tmp_path, on_its_own):
    """The master's intermediateUpdate callback: once the ball returned early at a bounce, the consumer (calling
    intermediateUpdate every 10 ms of its step) is asked to return early at the bounce and integrates up to it, so
    it is not rolled back; only where its first intermediate update comes after the bounce is it rolled back.
    A consumer that declares it returns early only on request (mightReturnEarlyFromDoStep = false,
    canReturnEarlyAfterIntermediateUpdate = true) is instantiated with earlyReturnAllowed and the callback too."""
    consumer = fmus["switch_consumer"]
    if not on_its_own:
        consumer = patch_model_description(consumer, tmp_path / "on_request.fmu", lambda d: d.replace(
            b'mightReturnEarlyFromDoStep="true"', b'mightReturnEarlyFromDoStep="false"'))
    frame, notes = run(tmp_path, f"""
        [experiment]
        stop = 3.0
        step = 0.1
        event_mode = true
        [components.ball]
        fmu = "{fmus['ball_cs']}"
        [components.use]
        fmu = "{consumer}"
        parameters = {{ u = -1.0, max_substep = 0.01 }}
        [[connections]]
        from = "ball.last_bounce"
        to = "use.u"
        [output]
        fmi_log = true
        """)
    for t, x in zip(frame["time"], frame["use.x"]):
        assert x == pytest.approx(exact_integral_of_last_bounce(t), abs=1e-9)
    log = (tmp_path / "results" / "s.fmi.log").read_text()
    assert "intermediateUpdate=<callback>) -> use" in log
    assert log.count("fmi3SetFMUState(instance=use") == 1
    assert any("10 early returns at another's asked for through intermediateUpdate instead of a rollback" in n
               for n in notes)


@pytest.mark.parametrize("table, key, message", [
    ("experiment", "event_mode = \"yes\"", "[experiment] event_mode must be true or false"),
    ("components.c", "event_mode = 1", "event_mode must be true or false"),
    ("components.c", "event_mode = true", "component 'c': event_mode = true needs an FMI 3.0 co-simulation FMU with "
                                          "hasEventMode = true"),
    ("experiment", "event_mode = true", "[experiment] event_mode = true, but no component is an FMI 3.0 "
                                        "co-simulation FMU with hasEventMode = true"),
])
def test_bad_event_mode_settings_are_refused(build_test_fmu, tmp_path, capsys, table, key, message):
    fmu = build_test_fmu("counter", "3.0")
    extra = {"experiment": "", "components.c": ""}
    extra[table] = key + "\n"
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 1.0\nstep = 0.1\n{extra['experiment']}[components.c]\nfmu = \"{fmu}\"\n"
                    f"{extra['components.c']}")
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv")]) == 2
    assert message in capsys.readouterr().err


def test_output_events_adds_the_rows_just_before_and_after_each_event(fmus, tmp_path):
    text = switch_scenario(fmus, 0.1, "gauss-seidel", True) + "[output]\nevents = true\n"
    frame, _ = run(tmp_path, textwrap.dedent(text))
    times = list(frame["time"])
    assert times == pytest.approx([0.0, 0.1, 0.2, 0.3, T_SWITCH, T_SWITCH, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    before, after = frame.iloc[4], frame.iloc[5]
    assert (before["src.y"], before["use.changes"], after["src.y"], after["use.changes"]) == (1, 0, 3, 1)
    assert before["use.x"] == after["use.x"] == pytest.approx(T_SWITCH, abs=1e-12)


def test_ball_event_rows_are_at_the_exact_bounce_times(fmus, tmp_path):
    """At a 0.5 s step the CSV still has every bounce: a row before (falling, h = 0) and one after (rising)."""
    frame, _ = run(tmp_path, f"""
        [experiment]
        stop = 3.0
        step = 0.5
        event_mode = true
        [components.ball]
        fmu = "{fmus['ball_cs']}"
        [output]
        events = true
        """)
    grid = [0.5 * k for k in range(7)]
    rows = frame[[not any(abs(t - g) < 1e-12 for g in grid) for t in frame["time"]]]
    assert list(rows["time"]) == pytest.approx([t for tb in exact_bounces() for t in (tb, tb)], abs=1e-9)
    assert all(rows["ball.h"].abs() < 1e-9)
    falling, rising = rows.iloc[0::2], rows.iloc[1::2]
    assert all(falling["ball.v"] < 0) and all(rising["ball.v"] >= 0)
    assert list(rising["ball.bounces"]) == list(range(1, 12))


def test_output_events_without_event_mode_is_refused(build_test_fmu, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\n[components.c]\nfmu = "{build_test_fmu("counter", "3.0")}"\n'
                    "[output]\nevents = true\n")
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv")]) == 2
    assert "[output] events = true records the rows at events: it needs a model-exchange component, or event mode" \
        in capsys.readouterr().err


def test_linear_inputs_are_refused_with_event_mode(fmus, build_test_fmu, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 1.0
        step = 0.1
        event_mode = true
        [components.src]
        fmu = "{fmus['switch_source']}"
        [components.i]
        fmu = "{build_test_fmu('integrator', '2.0')}"
        input_approximation = "linear"
        [[connections]]
        from = "src.y"
        to = "i.u"
        """))
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv")]) == 2
    assert "input_approximation = 'linear' (i) would extrapolate over the wrong span: use 'zoh'" in \
        capsys.readouterr().err


def test_experiment_event_mode_must_be_a_bool():
    from cosim.core.errors import ConfigError
    from cosim.core.experiment import Experiment

    with pytest.raises(ConfigError, match="event_mode must be true or false, not 'yes'"):
        Experiment(0.0, 1.0, 0.1, event_mode="yes").check()
