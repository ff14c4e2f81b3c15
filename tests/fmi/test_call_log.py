"""The FMI call log (`cosim run --log-fmi-calls`, `[output] fmi_log = true`): every FMI call, FMI 2.0 and 3.0,
co-simulation and model exchange, in FMPy's line format, the same on every executor.

References: FMPy's own `fmi_call_logger` on the same FMU (the same lines for the same calls), and the calling
sequence the FMI 2.0 co-simulation state machine allows (fmi2 standard, section 4.2.4)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from cosim.cli import main

STATE_MACHINE = re.compile(   # FMI 2.0 co-simulation: instantiate, setup, initialisation, steps, terminate, free
    r"Instantiate SetupExperiment (Set\w+ )*EnterInitializationMode (Set\w+ |Get\w+ )*ExitInitializationMode "
    r"((Set\w+ |Get\w+ )*DoStep )+(Get\w+ )*Terminate FreeInstance $")


def _scenario(tmp_path: Path, lag: Path, gain: Path, extra: str = "") -> Path:
    """A loop of two FMUs: lag.y -> gain.u, gain.y -> lag.u."""
    path = tmp_path / "loop.toml"
    path.write_text(f'connections = ["lag.y -> gain.u", "gain.y -> lag.u"]\n'
                    f'[experiment]\nstop = 0.004\nstep = 0.001\n'
                    f'[components.lag]\nfmu = "{lag}"\nparameters = {{ K = 2.0 }}\n'
                    f'[components.gain]\nfmu = "{gain}"\nparameters = {{ k = -0.5, offset = 1.0 }}\n{extra}')
    return path


def _log(path: Path) -> list[str]:
    """The log's lines without the FMUs' extraction folders (a new temporary folder per run)."""
    return [re.sub(r'(resourceLocation|resourcePath)="[^"]*"', r'\1="..."', line)
            for line in path.read_text().splitlines()]


def _run(scenario: Path, csv: Path, *options: str) -> list[str]:
    assert main(["run", str(scenario), "-o", str(csv), "--quiet", *options]) == 0
    return _log(csv.with_suffix(".fmi.log"))


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_call_log_is_the_same_on_every_executor(build_test_fmu, tmp_path, capsys, version):
    scenario = _scenario(tmp_path, build_test_fmu("first_order_lag", version), build_test_fmu("gain", version))
    native = _run(scenario, tmp_path / "native.csv", "--log-fmi-calls")
    assert "lag, gain called back from C" in capsys.readouterr().out
    compiled = _run(scenario, tmp_path / "compiled.csv", "--log-fmi-calls", "--no-native")
    interpreted = _run(scenario, tmp_path / "interpreted.csv", "--log-fmi-calls", "--debug")
    assert native == compiled == interpreted
    p = "fmi3" if version == "3.0" else "fmi2"
    steps = [line for line in native if line.startswith(f"{p}DoStep(")]
    assert len(steps) == 8 and steps[0].startswith(f"{p}DoStep(instance=lag, currentCommunicationPoint=0.0, "
                                                   "communicationStepSize=0.001" if version == "3.0" else
                                                   f"{p}DoStep(c=lag, currentCommunicationPoint=0.0, "
                                                   "communicationStepSize=0.001")
    c = "instance" if version == "3.0" else "c"
    assert sorted(native[-2:]) == [f"{p}FreeInstance({c}=gain)", f"{p}FreeInstance({c}=lag)"]
    # the CSV is the one a run without the log writes
    assert main(["run", str(scenario), "-o", str(tmp_path / "plain.csv"), "--quiet"]) == 0
    assert (tmp_path / "plain.csv").read_bytes() == (tmp_path / "native.csv").read_bytes()


def test_the_calls_follow_the_fmi2_state_machine_and_move_the_values(build_test_fmu, tmp_path, capsys):
    scenario = _scenario(tmp_path, build_test_fmu("first_order_lag"), build_test_fmu("gain"))
    log = _run(scenario, tmp_path / "out.csv", "--log-fmi-calls")
    for name in ("lag", "gain"):
        mine = [line for line in log if re.search(rf"\((c|instanceName)=\"?{name}\b", line)]
        sequence = "".join(re.match(r"fmi2(\w+)\(", line).group(1) + " " for line in mine)
        assert STATE_MACHINE.fullmatch(sequence), sequence
    # the value gain.y read from gain is the value written into lag.u next: the log shows the exchange
    got = [line for line in log if line.startswith("fmi2GetReal(c=gain")]
    put = [line for line in log if line.startswith("fmi2SetReal(c=lag, vr=[1]")]
    assert got and put
    value = re.search(r"value=\[([^\]]*)\]", got[0]).group(1).split(", ")
    assert re.search(r"value=\[([^\]]*)\]", put[0]).group(1) in value


def test_the_lines_are_fmpys_for_the_same_calls(build_test_fmu, tmp_path, capsys):
    """FMPy's own fmi_call_logger on the FMU alone writes the same lines for the same calls (its instance is an
    address, ours the instance's name)."""
    import fmpy

    fmu = build_test_fmu("first_order_lag")
    theirs: list[str] = []
    fmpy.simulate_fmu(str(fmu), stop_time=0.04, output_interval=0.01, fmi_call_logger=theirs.append)
    ours = _run(fmu, tmp_path / "alone.csv", "--log-fmi-calls", "--stop-time", "0.04")

    def same(lines: list[str], fname: str) -> list[str]:
        """The lines of `fname`, numbers to 12 digits: FMPy steps by differences of its time grid
        (0.03 - 0.02 = 0.009999999999999998), the master by its step."""
        return [re.sub(r"\d+\.\d+(e-?\d+)?", lambda m: f"{float(m.group()):.12g}",
                       re.sub(r"\bc=0x[0-9a-f]+", "c=first_order_lag", x)) for x in lines if x.startswith(fname + "(")]
    for fname in ("fmi2DoStep", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate"):
        assert same(ours, fname) == same(theirs, fname)
    assert len([x for x in ours if x.startswith("fmi2DoStep(")]) == 4


def test_model_exchange_calls_are_logged_on_every_executor(me_only, tmp_path, capsys):
    fmu = me_only("first_order_lag", "2.0")
    native = _run(fmu, tmp_path / "me.csv", "--log-fmi-calls", "--stop-time", "0.01")
    assert native == _run(fmu, tmp_path / "me_debug.csv", "--log-fmi-calls", "--stop-time", "0.01", "--debug")
    names = {re.match(r"(\w+)\(", line).group(1) for line in native}
    assert {"fmi2EnterContinuousTimeMode", "fmi2GetDerivatives", "fmi2SetContinuousStates",
            "fmi2CompletedIntegratorStep", "fmi2NewDiscreteStates"} <= names
    assert any(re.fullmatch(r"fmi2CompletedIntegratorStep\(c=\w+, noSetFMUStatePriorToCurrentPoint=True, "
                            r"enterEventMode=0, terminateSimulation=0\) -> OK", line) for line in native), native


def test_fmi_log_in_the_scenario_is_validated_and_turns_the_log_on(build_test_fmu, tmp_path, capsys):
    lag, gain = build_test_fmu("first_order_lag"), build_test_fmu("gain")
    bad = _scenario(tmp_path, lag, gain, "[output]\nfmi_log = \"yes\"\n")
    assert main(["run", str(bad), "-o", str(tmp_path / "bad.csv")]) == 2
    assert "[output] fmi_log" in capsys.readouterr().err
    on = _scenario(tmp_path, lag, gain, "[output]\nfmi_log = true\n")
    assert main(["run", str(on), "-o", str(tmp_path / "on.csv"), "--quiet"]) == 0
    assert any(line.startswith("fmi2DoStep(c=lag") for line in _log(tmp_path / "on.fmi.log"))


def test_fmi_log_in_the_scenario_holds_for_python_runs_too(build_test_fmu, tmp_path):
    """run_scenario and Simulation act on [output] fmi_log as `cosim run` does (it is not ignored from Python):
    the same lines beside the CSV, and beside [output] csv for a run that writes no file."""
    from cosim import Simulation, load_scenario, run_scenario

    scenario = _scenario(tmp_path, build_test_fmu("first_order_lag"), build_test_fmu("gain"),
                         f'[output]\nfmi_log = true\ncsv = "{tmp_path / "file.csv"}"\n')
    assert main(["run", str(scenario), "-o", str(tmp_path / "cli.csv"), "--quiet"]) == 0
    run_scenario(load_scenario(scenario), csv=tmp_path / "python.csv")
    assert _log(tmp_path / "python.fmi.log") == _log(tmp_path / "cli.fmi.log")
    with Simulation(load_scenario(scenario)) as sim:
        sim.run()
    assert _log(tmp_path / "file.fmi.log") == _log(tmp_path / "cli.fmi.log")
    assert not (tmp_path / "file.csv").exists()


def test_an_isolated_fmu_is_refused_rather_than_left_out_of_the_log(build_test_fmu, tmp_path, capsys):
    scenario = _scenario(tmp_path, build_test_fmu("first_order_lag"), build_test_fmu("gain"))
    assert main(["run", str(scenario), "-o", str(tmp_path / "iso.csv"), "--log-fmi-calls", "--isolate-all"]) != 0
    assert "run it without isolation to log its calls" in capsys.readouterr().err


def test_event_mode_calls_are_logged(build_test_fmu, tmp_path, capsys):
    """FMI 3.0 co-simulation in event mode: the time event of switch_source at t = 0.5 s shows as the standard's
    sequence, a step that asks for event handling, then enter event mode, update discrete states, enter step mode."""
    path = tmp_path / "events.toml"
    path.write_text(f'connections = ["src.y -> use.u"]\n[experiment]\nstop = 1.0\nstep = 0.25\nevent_mode = true\n'
                    f'[components.src]\nfmu = "{build_test_fmu("switch_source", "3.0")}"\n'
                    f'[components.use]\nfmu = "{build_test_fmu("switch_consumer", "3.0")}"\n')
    log = _run(path, tmp_path / "events.csv", "--log-fmi-calls")
    assert log == _run(path, tmp_path / "events_debug.csv", "--log-fmi-calls", "--debug")
    src = [re.match(r"fmi3(\w+)\(", x).group(1) for x in log if re.search(r"\((instance|instanceName)=\"?src\b", x)]
    assert "eventModeUsed=True" in next(x for x in log if x.startswith('fmi3InstantiateCoSimulation(instanceName="src"'))
    steps = [x for x in log if x.startswith("fmi3DoStep(instance=src")]
    flagged = [i for i, x in enumerate(steps) if "eventHandlingNeeded=True" in x]
    assert flagged, steps
    after = src[src.index("DoStep") :]
    assert "EnterEventMode" in after and "UpdateDiscreteStates" in after and "EnterStepMode" in after
    i = after.index("EnterEventMode")
    assert after.index("UpdateDiscreteStates", i) < after.index("EnterStepMode", i)


@pytest.mark.parametrize("options", [(), ("--debug",)])
def test_a_failing_call_ends_the_log_with_its_status(build_test_fmu, tmp_path, capsys, options):
    """crasher in mode 5 returns fmi2Error from the fmi2DoStep that reaches 0.02 s: the log (written though the run
    fails) ends that call with ERROR, then the clean-up the master still does."""
    path = tmp_path / "crash.toml"
    path.write_text(f'[experiment]\nstop = 0.05\nstep = 0.01\n[components.c]\nfmu = "{build_test_fmu("crasher")}"\n'
                    'parameters = { mode = 5, fail_time = 0.02 }\n')
    assert main(["run", str(path), "-o", str(tmp_path / "crash.csv"), "--quiet", "--log-fmi-calls", *options]) == 1
    log = _log(tmp_path / "crash.fmi.log")
    steps = [x for x in log if x.startswith("fmi2DoStep(")]
    assert steps[-1] == ("fmi2DoStep(c=c, currentCommunicationPoint=0.01, communicationStepSize=0.01, "
                         "noSetFMUStatePriorToCurrentPoint=1) -> ERROR")
    assert steps[0].endswith("-> OK") and len(steps) == 2
    assert log[-1] == "fmi2FreeInstance(c=c)"
