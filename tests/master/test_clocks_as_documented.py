"""Scheduled execution against the tick pattern the FMI project documents for its Clocks 3.0 test FMU, run with
our own model of it (tests/fmus/clocks_as_documented, written from that documentation, not the Reference FMU):

    time        0 1 2 3 4 5 6 7 8 9
    inClock1    + + + + + + + + + +   constant, 1 s, shift 0: a tick at the start time, after initialisation
    inClock2    + +             + +   triggered by the master (the scenario's `ticks`)
    inClock3            +             countdown set to 0 s at 4 s: a tick at that instant
    outClock    every fifth input tick (2, 6, 9 s), into the triggered input clock of tests/fmus/scheduled

and shifted fractional intervals (0.3 s from 0.1 s, tests/fmus/scheduled rebuilt with them) tick at exactly
0.1 + 0.3 k: the float the master computes with a whole k, never a sum that drifts.
"""
from __future__ import annotations

import math
import textwrap

import pytest
from patched_fmus import patch_model_description, rebuilt_test_fmu

from cosim.cli import main
from cosim.formats.load import load_scenario

CLOCK2 = (0.0, 1.0, 8.0, 9.0)
OUT_CLOCK = (2.0, 6.0, 9.0)


def scenario(tmp_path, fmus, step: float, extra: str = "") -> object:
    path = tmp_path / "clocks.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 9.0
        step = {step}
        [components.clocks]
        fmu = "{fmus['clocks_as_documented']}"
        interface = "scheduled-execution"
        ticks = {{ inClock2 = [0.0, 1.0, 8.0, 9.0] }}
        [components.se]
        fmu = "{fmus['scheduled']}"
        interface = "scheduled-execution"
        [[connections]]
        from = "clocks.output3"
        to = "clocks.input2"
        [[connections]]
        from = "clocks.outClock"
        to = "se.triggered"
        """) + extra)
    return path


@pytest.fixture(scope="module")
def fmus(build_test_fmu):
    return {n: build_test_fmu(n, "3.0") for n in ("clocks_as_documented", "scheduled")}


@pytest.mark.parametrize("step", [1.0, 0.5, 3.0])
def test_the_documented_tick_counts(fmus, tmp_path, step):
    frame = load_scenario(scenario(tmp_path, fmus, step)).execution(csv=False).run()
    assert list(frame["time"]) == pytest.approx([k * step for k in range(round(9 / step) + 1)])
    for _, row in frame.iterrows():
        t = row["time"]
        n1 = math.floor(t + 1e-9) + 1                     # 0, 1, ..., t: the start time included
        n2 = sum(1 for x in CLOCK2 if x <= t + 1e-9)
        n3 = int(t >= 4.0 - 1e-9)
        assert (row["clocks.inClock1Ticks"], row["clocks.inClock2Ticks"], row["clocks.inClock3Ticks"]) == (n1, n2, n3)
        assert row["clocks.totalInClockTicks"] == n1 + n2 + n3
        assert row["clocks.output3"] == 1000 * n3
        # input2 is set from output3 (1000 from 4 s) before each activation: added at inClock2's ticks after it,
        # 8 and 9 s, at any step (set only between steps, the partition at 9 s would see the 0 the one at 8 s left
        # when both fall in one step)
        assert row["clocks.result2"] == 1000 * sum(1 for x in CLOCK2 if 4.0 < x <= t + 1e-9)
        assert row["se.n_triggered"] == sum(1 for x in OUT_CLOCK if x <= t + 1e-9)
    final = frame.iloc[-1]
    assert (final["clocks.inClock1Ticks"], final["clocks.inClock2Ticks"], final["clocks.inClock3Ticks"],
            final["clocks.totalInClockTicks"], final["se.n_triggered"]) == (10, 4, 1, 15, 3)
    assert final["se.t_last"] == 9.0 and final["se.seq"] == 23   # the triggered partition ran last, at 9 s


def test_output_clocks_both_ways_between_two_fmus_are_refused(fmus, tmp_path, capsys):
    """One of the two steps first, so the other's output clock would tick its partitions after it stepped past."""
    path = scenario(tmp_path, fmus, 1.0, '[[connections]]\nfrom = "se.out"\nto = "clocks.inClock2"\n')
    assert main(["validate", str(path)]) == 2
    assert "steps before" in capsys.readouterr().err


def test_ticks_from_a_component_config(fmus, tmp_path):
    """`ticks` in a component's config file holds as in its table (as the other component keys)."""
    (tmp_path / "clocks_component.toml").write_text(
        f'fmu = "{fmus["clocks_as_documented"]}"\ninterface = "scheduled-execution"\n'
        'ticks = { inClock2 = [0.0, 1.0, 8.0, 9.0] }\n')
    path = tmp_path / "via_config.toml"
    path.write_text('[experiment]\nstop = 9.0\nstep = 1.0\n[components.clocks]\nconfig = "clocks_component.toml"\n')
    assert load_scenario(path).execution(csv=False).run().iloc[-1]["clocks.inClock2Ticks"] == 4


def test_map_on_a_scheduled_execution_fmu_is_refused(fmus, tmp_path, capsys):
    """Renamed, its ticks, clock connections and inputs before activations would miss the FMU itself."""
    path = scenario(tmp_path, fmus, 1.0)
    path.write_text(path.read_text().replace('interface = "scheduled-execution"\nticks',
                                             'interface = "scheduled-execution"\nmap = { n1 = "inClock1Ticks" }\nticks'))
    assert main(["validate", str(path)]) == 2
    assert 'map renames co-simulation and model-exchange FMUs, not interface = "scheduled-execution"' in \
        capsys.readouterr().err


@pytest.mark.parametrize("key, message", [
    ("ticks = { inClock1 = [1.0] }", "ticks.inClock1: the master ticks triggered input clocks only; 'inClock1' is an "
                                     "input clock with intervalVariability constant (triggered input clocks: inClock2)"),
    ("ticks = { inClok2 = [1.0] }", "'inClok2' has no variable by that name (did you mean 'inClock2'?)"),
    ('ticks = { inClock2 = 1.0 }', "ticks.inClock2 must be a list of times in s"),
    ('ticks = { inClock2 = [-1.0, 1.0] }', "component 'clocks': ticks.inClock2 = -1.0 s is before the start time 0.0 s"),
])
def test_wrong_ticks_are_refused(fmus, tmp_path, capsys, key, message):
    path = scenario(tmp_path, fmus, 1.0)
    path.write_text(path.read_text().replace("ticks = { inClock2 = [0.0, 1.0, 8.0, 9.0] }", key))
    assert main(["validate", str(path)]) == 2
    assert message in capsys.readouterr().err


@pytest.fixture(scope="module")
def shifted(tmp_path_factory):
    """tests/fmus/scheduled with its periodic clock every 0.3 s from 0.1 s (and no countdown set)."""
    return rebuilt_test_fmu("scheduled", {"model.toml": ("interval = 0.1\nshift = 0.1\n", "interval = 0.3\nshift = 0.1\n"),
                                          "model.c": ("m->countdown_interval = 0.1;", "(void)0;")},
                            tmp_path_factory.mktemp("shifted"))


@pytest.mark.parametrize("step", [0.1, 0.25])
def test_a_shifted_fractional_interval_ticks_at_exactly_k_times_it(shifted, tmp_path, step):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstart = 0.0\nstop = 60.0\nstep = {step}\n[components.se]\nfmu = "{shifted}"\n'
                    'interface = "scheduled-execution"\n')
    frame = load_scenario(path).execution(csv=False).run()
    ticks = [0.1 + k * 0.3 for k in range(200)]
    drifting = [0.1]
    for _ in range(199):
        drifting.append(drifting[-1] + 0.3)
    assert any(a != b for a, b in zip(ticks, drifting))   # a sum of intervals would miss some of them
    for _, row in frame.iterrows():
        n = sum(1 for x in ticks if x <= row["time"] + 1e-9)
        assert row["se.n_periodic"] == n
        if n:
            assert row["se.t_last"] == ticks[n - 1]           # exactly, to the bit
    assert frame.iloc[-1]["se.n_periodic"] == 200


@pytest.mark.parametrize("step", [1.0, 3.0])
def test_the_output_clock_ticks_an_fmu_in_event_mode(build_test_fmu, tmp_path, step):
    """outClock into tests/fmus/clock_counter in co-simulation event mode: an event at each of its ticks (2, 6, 9 s,
    pieces end at the scheduled-execution FMU's ticks), where the counter samples the clocked totalInClockTicks:
    5, 10 and 15 by the output clock's definition."""
    path = tmp_path / "se2cs.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 9.0
        step = {step}
        event_mode = true
        [components.clocks]
        fmu = "{build_test_fmu('clocks_as_documented', '3.0')}"
        interface = "scheduled-execution"
        ticks = {{ inClock2 = [0.0, 1.0, 8.0, 9.0] }}
        [components.b]
        fmu = "{build_test_fmu('clock_counter', '3.0')}"
        [[connections]]
        from = "clocks.outClock"
        to = "b.trigger"
        [[connections]]
        from = "clocks.totalInClockTicks"
        to = "b.value"
        """))
    execution = load_scenario(path).execution(csv=False)
    frame = execution.run()
    for _, row in frame.iterrows():
        n = sum(1 for x in OUT_CLOCK if x <= row["time"] + 1e-9)
        assert (row["b.count"], row["b.sampled"]) == (n, 5 * n)
    assert any("event mode (b): 3 events handled" in note for note in execution.result.notes)


@pytest.mark.parametrize("step", [0.05, 0.25])
def test_an_output_clock_of_an_fmu_in_event_mode_runs_a_partition_in_the_event(build_test_fmu, tmp_path, step):
    """clock_ticker's output clock `third` (every third tick of 0.05 + 0.1 k: 0.25, 0.55, 0.85 s) into the triggered
    input clock of tests/fmus/scheduled: the partition runs in the event at that time, so the row at 0.25 s already
    shows it (t_last 0.25)."""
    path = tmp_path / "cs2se.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 1.0
        step = {step}
        event_mode = true
        [components.a]
        fmu = "{build_test_fmu('clock_ticker', '3.0')}"
        [components.se]
        fmu = "{build_test_fmu('scheduled', '3.0')}"
        interface = "scheduled-execution"
        [[connections]]
        from = "a.third"
        to = "se.triggered"
        """))
    frame = load_scenario(path).execution(csv=False).run()
    thirds = (0.25, 0.55, 0.85)
    for _, row in frame.iterrows():
        t = row["time"]
        assert row["se.n_triggered"] == sum(1 for x in thirds if x <= t + 1e-9)
        assert row["se.n_periodic"] == math.floor(t / 0.1 + 1e-9)
        if any(abs(t - x) < 1e-9 for x in thirds):
            assert row["se.t_last"] == pytest.approx(t, abs=1e-12) and row["se.seq"] % 10 == 3


def test_a_clock_given_in_whole_counts_ticks_at_their_exact_quotient(build_test_fmu, tmp_path):
    """tests/fmus/scheduled's periodic clock declared also as intervalCounter = 1, shiftCounter = 1,
    resolution = 10: it ticks at the float nearest n / 10 (0.3, not 0.1 + 2 * 0.1 = 0.30000000000000004)."""
    fmu = patch_model_description(build_test_fmu("scheduled", "3.0"), tmp_path / "counted.fmu", lambda d: d.replace(
        b'intervalDecimal="0.1" shiftDecimal="0.1"',
        b'intervalDecimal="0.1" shiftDecimal="0.1" intervalCounter="1" shiftCounter="1" resolution="10"'))
    path = tmp_path / "counted.toml"
    path.write_text(f'[experiment]\nstop = 10.0\nstep = 0.1\n[components.se]\nfmu = "{fmu}"\n'
                    'interface = "scheduled-execution"\n')
    frame = load_scenario(path).execution(csv=False).run()
    assert 0.1 + 2 * 0.1 != 3 / 10
    for k, row in frame.iterrows():
        assert row["se.n_periodic"] == k
        if k and k % 2:   # the odd ticks run the periodic partition last (the countdown follows 0.1 s later)
            assert row["se.t_last"] == k / 10


def test_event_mode_and_ticks_survive_an_ssp_round_trip(fmus, build_test_fmu, tmp_path, capsys):
    """[experiment] event_mode, a component's event_mode and ticks go into the package's annotations (they were lost
    silently: the imported run had no event mode); a clock connection, which SSP 1.0 has no connector type for, is
    refused by name."""
    from cosim.formats.ssp_import import export_ssp, load_ssp

    path = tmp_path / "mixed.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 9.0
        step = 1.0
        event_mode = true
        [components.clocks]
        fmu = "{fmus['clocks_as_documented']}"
        interface = "scheduled-execution"
        ticks = {{ inClock2 = [0.0, 1.0, 8.0, 9.0] }}
        [components.ball]
        fmu = "{build_test_fmu('ball_cs', '3.0')}"
        event_mode = true
        """))
    loaded = load_ssp(export_ssp(load_scenario(path), tmp_path / "mixed.ssp"))
    assert loaded.experiment.event_mode and loaded.components["ball"].event_mode
    assert loaded.components["clocks"].ticks == {"inClock2": [0.0, 1.0, 8.0, 9.0]}
    execution = loaded.execution(csv=False)
    frame = execution.run()
    assert frame.iloc[-1]["clocks.inClock2Ticks"] == 4 and frame.iloc[-1]["ball.bounces"] == 11
    assert any("event mode (ball)" in note for note in execution.result.notes)
    assert main(["export-ssp", str(scenario(tmp_path, fmus, 1.0)), "-o", str(tmp_path / "c.ssp")]) == 2
    assert "connection clocks.outClock -> se.triggered: SSP 1.0 has no connector type for clocks" in \
        capsys.readouterr().err
