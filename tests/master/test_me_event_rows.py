"""[output] events = true with model-exchange FMUs (cosim.master.event_rows): two rows at each event, the values
just before it and just after it, against the exact event times and values, FMPy's result with record_events,
FMI 2.0 and 3.0, in process and isolated, on every executor.

Test FMUs (tests/fmus): bouncing_ball (state events: v -> -e v at h = 0), timed_decay (x' = -k x, k 1 -> 3 at
the time event t = 0.5 s), integrator (co-simulation, y' = u).
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.fmi.model_exchange import MEComponent

VERSIONS = ["2.0", "3.0"]
G, E, V_MIN = 9.81, 0.7, 0.1


def exact_bounces() -> list[tuple[float, float]]:
    """(time, velocity just before) of each bounce of the ball dropped from 1 m, the last one where it comes to rest."""
    v, t, out = math.sqrt(2 * G), math.sqrt(2 / G), []
    while True:
        out.append((t, -v))
        v *= E
        if v < V_MIN:
            return out
        t += 2 * v / G


def run(tmp_path, text: str, name: str = "s", *args: str) -> pd.DataFrame:
    path = tmp_path / f"{name}.toml"
    path.write_text(textwrap.dedent(text))
    csv = tmp_path / f"{name}.csv"
    assert main(["run", str(path), "-o", str(csv), "--quiet", *args]) == 0
    return pd.read_csv(csv)


def off_grid(frame: pd.DataFrame, step: float) -> pd.DataFrame:
    k = frame["time"] / step
    return frame[(k - k.round()).abs() > 1e-9]


def ball(path, events: bool, extra: str = "") -> str:
    return f"""
        [experiment]
        stop = 3.0
        step = 0.5
        [components.b]
        fmu = "{path}"
        solver = {{ rtol = 1e-8 }}
        {extra}
        [output]
        events = {str(events).lower()}
        """


@pytest.mark.parametrize("version", VERSIONS)
def test_ball_rows_at_the_exact_bounce_times_before_and_after(build_test_fmu, tmp_path, capsys, me_path, version):
    """At a 0.5 s step every bounce is in the CSV: a row at its exact time (1e-6 s) falling at the floor, then one
    rising at -e times that velocity (at rest after the last); the grid's rows are those of the run without. On
    the C path (its step in C, called from the Python step: the kernel gives way) and on Python callbacks."""
    path = build_test_fmu("bouncing_ball", version)
    frame = run(tmp_path, ball(path, True), "with")
    out = capsys.readouterr().out
    assert "native stepping: off, [output] events with model exchange runs in the Python step" in out
    assert ("step in C (me_native.c), the step called from the Python step" if me_path == "c" else
            "a Python callback into the FMU's C functions (the C path is unavailable") in out
    plain = run(tmp_path, ball(path, False), "without")
    exact = exact_bounces()
    rows = off_grid(frame, 0.5)
    assert len(rows) == 2 * len(exact) == 22
    before, after = rows.iloc[0::2], rows.iloc[1::2]
    np.testing.assert_array_equal(before["time"].to_numpy(), after["time"].to_numpy())
    np.testing.assert_allclose(before["time"], [t for t, _ in exact], rtol=0, atol=1e-6)
    np.testing.assert_allclose(before["b.v"], [v for _, v in exact], rtol=1e-5)
    np.testing.assert_allclose(after["b.v"].iloc[:-1], -E * before["b.v"].iloc[:-1], rtol=1e-10)   # 12 digits in the CSV
    assert after["b.v"].iloc[-1] == 0 and after["b.resting"].iloc[-1] == 1 and before["b.resting"].sum() == 0
    assert np.abs(rows["b.h"]).max() < 1e-9
    np.testing.assert_array_equal(after["b.bounces"], before["b.bounces"] + 1)
    pd.testing.assert_frame_equal(frame.drop(rows.index).reset_index(drop=True), plain)


@pytest.mark.parametrize("version", VERSIONS)
def test_ball_rows_are_fmpys_with_record_events(build_test_fmu, tmp_path, version):
    """fmpy.simulate_fmu(record_events=True) gives the same rows: the grid, and two rows per event at its time."""
    import fmpy

    path = build_test_fmu("bouncing_ball", version)
    frame = run(tmp_path, ball(path, True))
    ref = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", stop_time=3.0, output_interval=0.5,
                            relative_tolerance=1e-8, record_events=True)
    assert len(frame) == len(ref) == 29
    # fmpy gives rtol to CVODE as its local tolerance: its last bounce is 1.0e-6 s late (ours 1.2e-9 s)
    np.testing.assert_allclose(frame["time"], ref["time"], rtol=0, atol=2e-6)
    np.testing.assert_allclose(frame["b.v"], ref["v"], rtol=0, atol=1e-5)
    np.testing.assert_array_equal(frame["b.bounces"], ref["bounces"])


def decay(path, step: float, every: int = 1) -> str:
    return f"""
        [experiment]
        stop = 1.0
        step = {step}
        [components.d]
        fmu = "{path}"
        solver = {{ rtol = 1e-10 }}
        [output]
        events = true
        every = {every}
        """


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("step, every, grid_row", [(0.04, 1, False), (0.1, 1, True), (0.1, 2, False)])
def test_time_event_rows_inside_a_step_and_on_a_communication_point(build_test_fmu, tmp_path, version, step, every,
                                                                    grid_row):
    """k switches 1 -> 3 at t = 0.5 s: a row with k = 1 and one with k = 3 there, x = exp(-0.5) in both. Inside a
    step (0.04 s) both are event rows; on a communication point whose row is recorded (0.1 s) the row after is the
    grid's own (two rows at 0.5 s, not three); one that is not recorded (every = 2) gets both."""
    frame = run(tmp_path, decay(build_test_fmu("timed_decay", version), step, every))
    at = frame[(frame["time"] - 0.5).abs() < 1e-12]
    assert list(at["d.k"]) == [1.0, 3.0]
    np.testing.assert_allclose(at["d.x"], math.exp(-0.5), rtol=1e-8)
    assert list(at["time"]) == [0.5, 0.5]
    recorded = [round(step * every * j, 10) for j in range(round(1.0 / (step * every)) + 1)]
    assert (0.5 in recorded) == grid_row
    np.testing.assert_allclose(frame.drop(at.index)["time"], [t for t in recorded if t != 0.5], rtol=0, atol=1e-12)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_step_event_at_a_communication_point_has_its_row_before(build_test_fmu, tmp_path, version):
    """timed_decay asks for a step event from t_step = 0.33 s on: completedIntegratorStep at the point 0.4 s; the
    row before it (stepped = 0) comes before the point's own row (stepped = 1), x the same in both."""
    text = decay(build_test_fmu("timed_decay", version), 0.1)
    frame = run(tmp_path, text.replace('solver = {', 'parameters = { t_step = 0.33 }\n        solver = {'))
    at = frame[(frame["time"] - 0.4).abs() < 1e-12]
    assert list(at["d.stepped"]) == [0, 1] and list(at["d.k"]) == [1.0, 1.0]
    np.testing.assert_allclose(at["d.x"], math.exp(-0.4), rtol=1e-8)
    assert len(frame) == 11 + 2     # the grid, and the rows before the step event and the time event (on points)


def test_a_multi_rate_component_s_rows_wait_for_the_base_step_they_fall_in(build_test_fmu, tmp_path):
    """step_multiplier = 4 at a 0.04 s base step: the decay steps from 0.48 to 0.64 s in base step 12 and meets its
    time event at 0.59 s there; the rows come between the grid's 0.56 and 0.60 s rows, not before 0.52 s."""
    text = decay(build_test_fmu("timed_decay", "2.0"), 0.04)
    frame = run(tmp_path, text.replace('solver = {', 'parameters = { t_switch = 0.59 }\n        step_multiplier = 4'
                                                      '\n        solver = {'))
    times = frame["time"].to_numpy()
    assert np.all(np.diff(times) >= 0)
    at = np.flatnonzero(np.abs(times - 0.59) < 1e-12)
    assert list(frame["d.k"].iloc[at]) == [1.0, 3.0]
    assert times[at[0] - 1] == pytest.approx(0.56) and times[at[1] + 1] == pytest.approx(0.60)


def chain(me, integrator, extra: str = "") -> str:
    return f"""
        [experiment]
        stop = 1.0
        step = 0.04
        {extra}
        [components.d]
        fmu = "{me}"
        map = {{ state = "x" }}
        solver = {{ rtol = 1e-10 }}
        [components.i]
        fmu = "{integrator}"
        [[connections]]
        from = "d.state"
        to = "i.u"
        [output]
        events = true
        """


@pytest.mark.parametrize("version", VERSIONS)
def test_the_other_columns_hold_their_values_at_the_last_communication_point(build_test_fmu, tmp_path, version):
    """timed_decay (mapped: its x is the scenario's state) into a co-simulation integrator: in the rows at the event
    at 0.5 s, inside the step from 0.48 s, the integrator's column is its value at 0.48 s; the same CSV bytes with
    --debug (interpreted step), native = false (compiled step) and by default (the native kernel's fallback)."""
    me, integrator = build_test_fmu("timed_decay", version), build_test_fmu("integrator", "2.0")
    frame = run(tmp_path, chain(me, integrator), "default")
    at = frame[(frame["time"] - 0.5).abs() < 1e-12]
    last = frame[(frame["time"] - 0.48).abs() < 1e-12]
    assert list(at["d.k"]) == [1.0, 3.0] and len(last) == 1
    assert list(at["i.y"]) == [last["i.y"].iloc[0]] * 2
    np.testing.assert_allclose(at["d.state"], math.exp(-0.5), rtol=1e-8)
    run(tmp_path, chain(me, integrator), "debug", "--debug")
    run(tmp_path, chain(me, integrator, "native = false"), "compiled")
    data = (tmp_path / "default.csv").read_bytes()
    assert (tmp_path / "debug.csv").read_bytes() == data == (tmp_path / "compiled.csv").read_bytes()


@pytest.mark.parametrize("version", VERSIONS)
def test_isolated_rows_are_the_in_process_ones(build_test_fmu, tmp_path, version):
    path = build_test_fmu("bouncing_ball", version)
    run(tmp_path, ball(path, True), "inproc")
    run(tmp_path, ball(path, True, "isolate = true"), "isolated")
    assert (tmp_path / "isolated.csv").read_bytes() == (tmp_path / "inproc.csv").read_bytes()


def test_event_rows_under_step_control(build_test_fmu, tmp_path):
    """The variable-step loop writes them too: the ball's first bounce (inside a step) with the decay's x at the
    step's start, the decay's time event at 0.5 s (a step's end) twice, k = 1 then 3."""
    frame = run(tmp_path, f"""
        [experiment]
        stop = 1.0
        step = 0.1
        [experiment.step_control]
        tolerance = 1e-4
        max_step = 0.1
        [components.d]
        fmu = "{build_test_fmu('timed_decay', '3.0')}"
        solver = {{ rtol = 1e-10 }}
        [components.b]
        fmu = "{build_test_fmu('bouncing_ball', '3.0')}"
        [output]
        events = true
        """)
    bounce = frame[(frame["time"] - exact_bounces()[0][0]).abs() < 1e-6]
    assert list(bounce["b.bounces"]) == [0, 1] and bounce["b.v"].iloc[1] == pytest.approx(-E * bounce["b.v"].iloc[0])
    np.testing.assert_allclose(bounce["d.x"], math.exp(-0.4), rtol=1e-8)
    assert list(frame[(frame["time"] - 0.5).abs() < 1e-12]["d.k"]) == [1.0, 3.0]


def test_a_restore_drops_the_rows_of_the_events_after_it(me_only):
    """Step control and iterated coupling repeat a step after set_state: the events of the discarded attempt leave
    no rows."""
    comp = MEComponent("d", me_only("timed_decay", "2.0"), rtol=1e-10)
    comp.instantiate()
    comp.setup(0.0, 1.0)
    comp.enter_initialization()
    comp.exit_initialization()
    comp.record_events(["x", "k"])
    try:
        comp.do_step(0.0, 0.4)
        state = comp.get_state()
        comp.do_step(0.4, 0.2)
        assert [r[0] for r in comp.event_rows] == [0.5]
        comp.set_state(state)
        assert comp.event_rows == []
        comp.do_step(0.4, 0.2)
        (t, before, after), = comp.take_event_rows()
        assert t == 0.5 and before[1] == 1.0 and after[1] == 3.0 and before[0] == pytest.approx(math.exp(-0.5))
        assert comp.take_event_rows() == []
        comp.free_state(state)
    finally:
        comp.free()


def test_event_rows_with_event_mode_and_model_exchange_are_refused(build_test_fmu, tmp_path, capsys):
    """Event mode writes its rows during the step, these after it: together they would come out of time order."""
    path = tmp_path / "s.toml"
    text = textwrap.dedent(decay(build_test_fmu("timed_decay", "2.0"), 0.1))
    path.write_text(text.replace("[experiment]", "[experiment]\nevent_mode = true") +
                    f'[components.src]\nfmu = "{build_test_fmu("switch_source", "3.0")}"\n')
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv")]) == 2
    assert "rows at the events of model-exchange components (d) are written after each step" in \
        capsys.readouterr().err
