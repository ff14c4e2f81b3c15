"""Clocks in FMI 3.0 co-simulation in event mode (cosim/master/events.py) with the clocked counter test FMUs
(tests/fmus/clock_ticker, clock_counter), against the tick counts the clocks' definitions give:

* the ticker's periodic input clock `tick` (constant, interval 0.1 s, shift 0.05 s) ticks at 0.05 + 0.1 k;
* its countdown input clock `alarm` ticks alarm_delay = 0.3 s after the start and after each alarm;
* its output clock `third` ticks at every third tick and triggers the counter's input clock `trigger`, whose
  clocked input `value` (from the ticker's clocked `ticks`) is sampled at each trigger.
"""
from __future__ import annotations

import math
import textwrap

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
from patched_fmus import rebuilt_test_fmu

from cosim.cli import main
from cosim.formats.load import load_scenario


@pytest.fixture(scope="module")
def fmus(build_test_fmu):
    return {n: build_test_fmu(n, "3.0") for n in ("clock_ticker", "clock_counter")}


def scenario(tmp_path, fmus, step: float, extra: str = "") -> str:
    path = tmp_path / "clocks.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 1.0
        step = {step}
        event_mode = true
        [components.a]
        fmu = "{fmus['clock_ticker']}"
        [components.b]
        fmu = "{fmus['clock_counter']}"
        [[connections]]
        from = "a.third"
        to = "b.trigger"
        [[connections]]
        from = "a.ticks"
        to = "b.value"
        """) + extra)
    return path


def ticks_until(t: float) -> int:
    return sum(1 for k in range(20) if 0.05 + 0.1 * k <= t + 1e-12)


@pytest.mark.parametrize("step", [0.1, 0.25, 0.5])
def test_clocked_counters_tick_as_their_clocks_say(fmus, tmp_path, step):
    execution = load_scenario(scenario(tmp_path, fmus, step)).execution(csv=False)
    frame = execution.run()
    assert list(frame["time"]) == pytest.approx([k * step for k in range(round(1 / step) + 1)])
    for _, row in frame.iterrows():
        t = row["time"]
        n = ticks_until(t)
        assert row["a.ticks"] == n and row["a.alarms"] == math.floor(t / 0.3 + 1e-9)
        assert row["b.count"] == n // 3 and row["b.sampled"] == 3 * (n // 3)
        if n:
            assert row["a.last_tick"] == pytest.approx(0.05 + 0.1 * (n - 1), abs=1e-12)
    assert any("event mode (a, b): 13 events handled" in note for note in execution.result.notes)


def test_each_tick_is_a_pair_of_event_rows(fmus, tmp_path):
    frame = load_scenario(scenario(tmp_path, fmus, 0.5, "[output]\nevents = true\n")).execution(csv=False).run()
    ticks = [round(0.05 + 0.1 * k, 12) for k in range(10)]
    alarms = [0.3, 0.6, 0.9]
    times = [round(t, 12) for t in frame["time"]]
    for t in ticks + alarms:
        assert times.count(t) == 2, t          # just before and just after
    assert times.count(0.5) == 1 and times.count(1.0) == 1


def test_clocks_without_event_mode_are_refused(fmus, tmp_path, capsys):
    path = scenario(tmp_path, fmus, 0.1)
    path.write_text(path.read_text().replace("event_mode = true", "event_mode = false"))
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "component 'a' has input clocks: tick (intervalVariability constant, interval 0.1 s); alarm " \
           "(intervalVariability countdown). Clocks are ticked in FMI 3.0 event mode only" in err


def test_the_ticker_reports_its_intervals_and_shift_through_fmpy(fmus):
    """fmi3GetIntervalDecimal: the periodic clock's interval changed once, then unchanged; the countdown clock's
    changed once per interval the model set; the triggered clock's not yet known. fmi3GetShiftDecimal: 0.05 s."""
    from fmpy.fmi3 import fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference

    path = fmus["clock_ticker"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(path)), modelIdentifier="clock_ticker",
                    instanceName="a")
    fmu.instantiate(eventModeUsed=True, earlyReturnAllowed=True)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()

    def intervals(names):
        n = len(names)
        vrs, values, qualifiers = (fmi3ValueReference * n)(*[vr[x] for x in names]), (fmi3Float64 * n)(), \
            (fmi3IntervalQualifier * n)()
        fmu.getIntervalDecimal(vrs, values, qualifiers)
        return [(round(v, 12), q) for v, q in zip(values, qualifiers)]

    assert intervals(["tick", "alarm", "third"]) == [(0.1, 2), (0.3, 2), (0.0, 0)]
    assert intervals(["tick", "alarm"]) == [(0.1, 1), (0.0, 1)]
    shifts = (fmi3Float64 * 1)()
    fmu.getShiftDecimal((fmi3ValueReference * 1)(vr["tick"]), shifts)
    assert shifts[0] == 0.05
    fmu.updateDiscreteStates()
    for _ in range(3):               # three ticks: the third ticks the output clock, read once
        fmu.setClock([vr["tick"]], [True])
        fmu.updateDiscreteStates()
    assert fmu.getInt32([vr["ticks"]]) == [3]
    assert fmu.getClock([vr["third"]]) == [True] and fmu.getClock([vr["third"]]) == [False]
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()


@pytest.mark.parametrize("variable, message", [
    ('name = "c"\ntype = "Clock"\ncausality = "input"\n', "clock 'c' needs interval_variability"),
    ('name = "c"\ntype = "Clock"\ncausality = "local"\ninterval_variability = "triggered"\n',
     "clock 'c' must have causality input or output"),
    ('name = "n"\ntype = "Integer"\ncausality = "output"\nstart = 0\nclocks = ["tik"]\n',
     "'n' is clocked by 'tik', which is not a clock"),
])
def test_the_builder_checks_clocks(tmp_path, variable, message):
    from cosim.core.errors import ConfigError
    from fmus.modeldescription import load_model

    (tmp_path / "model.toml").write_text('[model]\nname = "m"\nevents = true\nco_simulation_events = true\n'
                                         f'[[variables]]\n{variable}')
    with pytest.raises(ConfigError, match=message):
        load_model(tmp_path)


def test_a_clock_with_shift_0_ticks_at_the_start_time(fmus, tmp_path):
    """The ticker's periodic clock from 0 s (shift 0): its first tick is an event right after initialisation, so
    the first row already counts it; the counter's trigger at every third tick follows (0.2, 0.5, 0.8 s)."""
    ticker = rebuilt_test_fmu("clock_ticker", {"model.toml": ("shift = 0.05\n", "shift = 0.0\n")}, tmp_path)
    frame = load_scenario(scenario(tmp_path, {**fmus, "clock_ticker": ticker}, 0.1)).execution(csv=False).run()
    for _, row in frame.iterrows():
        n = math.floor(row["time"] / 0.1 + 1e-9) + 1
        assert (row["a.ticks"], row["a.last_tick"], row["b.count"]) == (n, pytest.approx(0.1 * (n - 1), abs=1e-12),
                                                                         n // 3)
