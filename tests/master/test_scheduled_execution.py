"""FMI 3.0 scheduled execution (`interface = "scheduled-execution"`, cosim/fmi/scheduled_execution.py).

* tests/fmus/scheduled: three model partitions on a periodic (0.1 s from 0.1 s), a countdown (set to 0.1 s at
  every odd periodic tick) and a triggered input clock (from the FMU's output clock `out`, every third periodic
  tick), priorities 1, 2, 3: the partition counts and their order at one instant as the clocks define them.
* tests/fmus/stopper (FMI 3.0) with its CoSimulation element renamed ScheduledExecution: an FMU that offers only
  scheduled execution but has no clocks: inspect shows it, run refuses it, and interface = "co-simulation" or
  "model-exchange" on it says which interface to load it with.
"""
from __future__ import annotations

import math
import textwrap

from pathlib import Path

import pytest
from patched_fmus import patch_model_description

from cosim.cli import main


@pytest.fixture(scope="module")
def scheduled(build_test_fmu, tmp_path_factory) -> Path:
    def only_scheduled_execution(data: bytes) -> bytes:
        data = data.replace(b'<CoSimulation modelIdentifier="stopper" canGetAndSetFMUState="true" '
                            b'canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" '
                            b'hasEventMode="false" providesIntermediateUpdate="false"/>',
                            b'<ScheduledExecution modelIdentifier="stopper" canGetAndSetFMUState="true"/>')
        assert b"<ScheduledExecution" in data and b"<CoSimulation" not in data
        return data

    return patch_model_description(build_test_fmu("stopper", "3.0"),
                                   tmp_path_factory.mktemp("se") / "stopper_se_fmi3.fmu", only_scheduled_execution)


def test_fmpy_reads_it_as_scheduled_execution_only(scheduled):
    import fmpy

    md = fmpy.read_model_description(str(scheduled))
    assert md.scheduledExecution is not None and md.coSimulation is None and md.modelExchange is None


def test_inspect_shows_it(scheduled, capsys):
    assert main(["inspect", str(scheduled)]) == 0
    out = capsys.readouterr().out
    assert "interfaces: scheduled execution\n" in out
    assert 'runs: load it with interface = "scheduled-execution" (or "auto")' in out
    assert "t_stop" in out and "steps" in out


@pytest.mark.parametrize("interface, message", [
    ("auto", "a scheduled-execution FMU needs input clocks (each activates a model partition); this one has none"),
    ("scheduled-execution", "a scheduled-execution FMU needs input clocks"),
    ("co-simulation", 'offers FMI 3.0 scheduled execution only; load it with interface = "scheduled-execution"'),
    ("model-exchange", 'offers FMI 3.0 scheduled execution only; load it with interface = "scheduled-execution"'),
])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_run_refuses_it(scheduled, tmp_path, capsys, command, interface, message):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.01\n[components.m]\nfmu = "{scheduled}"\n'
                    f'interface = "{interface}"\n')
    assert main([command, str(path), *(["-o", str(tmp_path / "o.csv")] if command == "run" else [])]) == 2
    assert message in capsys.readouterr().err


def partitions_scenario(tmp_path, fmu, step: float, interface: str = "scheduled-execution") -> Path:
    path = tmp_path / "se.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 1.0
        step = {step}
        [components.se]
        fmu = "{fmu}"
        interface = "{interface}"
        [[connections]]
        from = "se.out"
        to = "se.triggered"
        """))
    return path


@pytest.mark.parametrize("step", [0.1, 0.25, 0.5])
def test_partitions_run_at_their_clocks_ticks_in_priority_order(build_test_fmu, tmp_path, step):
    from cosim.formats.load import load_scenario

    fmu = build_test_fmu("scheduled", "3.0")
    frame = load_scenario(partitions_scenario(tmp_path, fmu, step)).execution(csv=False).run()
    for _, row in frame.iterrows():
        n = math.floor(row["time"] / 0.1 + 1e-9)           # periodic ticks 0.1, 0.2, ...
        assert (row["se.n_periodic"], row["se.n_countdown"], row["se.n_triggered"]) == (n, n // 2, n // 3)
        if n:
            assert row["se.t_last"] == pytest.approx(0.1 * n, abs=1e-12)
    final = frame.iloc[-1]
    assert final["se.seq"] == 12                            # at 1.0 s: periodic (priority 1), then countdown (2)
    if step == 0.1:   # at 0.6 s all three: periodic, countdown, then the triggered one its output clock ticked
        assert frame.loc[frame["time"].round(9) == 0.6, "se.seq"].item() == 23


def only_se(data: bytes) -> bytes:
    """tests/fmus/scheduled's model description without its ModelExchange and CoSimulation elements."""
    for element in (b"  <ModelExchange", b"  <CoSimulation"):
        start = data.index(element)
        data = data[:start] + data[data.index(b"/>", start) + 3:]
    return data


def test_auto_loads_a_scheduled_execution_only_fmu_as_such(build_test_fmu, tmp_path):
    """tests/fmus/scheduled also has co-simulation and model exchange; stripped of both, "auto" picks scheduled
    execution."""
    from cosim.formats.load import load_scenario

    fmu = patch_model_description(build_test_fmu("scheduled", "3.0"), tmp_path / "se_only.fmu", only_se)
    frame = load_scenario(partitions_scenario(tmp_path, fmu, 0.5, "auto")).execution(csv=False).run()
    assert list(frame.iloc[-1][["se.n_periodic", "se.n_countdown", "se.n_triggered"]]) == [10, 5, 3]


@pytest.mark.parametrize("interface", ["scheduled-execution", "auto"])
def test_isolate_all_leaves_a_scheduled_execution_fmu_in_the_master_with_a_note(build_test_fmu, tmp_path, capsys,
                                                                                   interface):
    """The isolation worker runs co-simulation and model exchange; --isolate-all (a blanket request) keeps a
    scheduled-execution FMU in process and says so, rather than failing the run."""
    import pandas as pd

    fmu = patch_model_description(build_test_fmu("scheduled", "3.0"), tmp_path / "se_only.fmu", only_se)
    scenario, csv = partitions_scenario(tmp_path, fmu, 0.5, interface), tmp_path / "iso.csv"
    assert main(["run", str(scenario), "-o", str(csv), "--isolate-all", "--quiet"]) == 0
    assert "se: not isolated: the isolation worker runs co-simulation and model-exchange FMUs" in capsys.readouterr().out
    assert list(pd.read_csv(csv).iloc[-1][["se.n_periodic", "se.n_countdown", "se.n_triggered"]]) == [10, 5, 3]


@pytest.mark.parametrize("step", [0.5, 0.25])
def test_a_rollback_takes_back_the_partitions_run_since(build_test_fmu, tmp_path, step):
    """Beside ball_cs in event mode with early return: at each bounce the scheduled-execution FMU is rolled back
    to the piece's start and stepped to the bounce, its clocks with it, so every partition runs once at its tick."""
    from cosim.formats.load import load_scenario

    path = tmp_path / "mix.toml"
    path.write_text(textwrap.dedent(f"""
        [experiment]
        stop = 2.0
        step = {step}
        event_mode = true
        [components.ball]
        fmu = "{build_test_fmu("ball_cs", "3.0")}"
        [components.se]
        fmu = "{build_test_fmu("scheduled", "3.0")}"
        interface = "scheduled-execution"
        """))
    execution = load_scenario(path).execution(csv=False)
    frame = execution.run()
    assert frame.iloc[-1]["ball.bounces"] == 4      # 0.45, 1.08, 1.53, 1.84 s
    assert any("the others rolled back" in n for n in execution.result.notes)
    for _, row in frame.iterrows():
        n = math.floor(row["time"] / 0.1 + 1e-9)
        assert (row["se.n_periodic"], row["se.n_countdown"]) == (n, n // 2)


def test_a_reset_forgets_the_last_runs_clocks(build_test_fmu):
    """A kept system runs again after reset (a sweep): an output clock of another FMU that ticks this one's
    triggered clock at the new start (before this FMU's exit_initialization) runs its partition then, as in the
    first run, instead of being refused as a tick before where the last run ended."""
    from cosim.fmi.scheduled_execution import SEComponent

    se = SEComponent("se", build_test_fmu("scheduled", "3.0"))
    try:
        se.connect_clock("out", se, "triggered")   # as the scenario's [[connections]] from se.out
        se.instantiate()
        for run in range(2):
            se.setup(0.0, 1.0)
            se.enter_initialization()
            se.trigger("triggered", 0.0)          # before exit_initialization: it waits for the schedule
            se.exit_initialization()
            assert se.get(["n_triggered"]) == [1], run
            step = se.stepper()
            for k in range(10):
                step(0.1 * k, 0.1)
            assert se.get(["n_periodic", "n_triggered"]) == [10, 1 + 10 // 3], run
            se.reset()
    finally:
        se.free()
