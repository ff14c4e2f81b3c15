"""A scheduled-execution-only FMI 3.0 FMU: `cosim inspect` shows it, `cosim run` and `validate` refuse it
(exit 2) saying that scheduled execution is not supported.

The FMU is tests/fmus/stopper (FMI 3.0) with its CoSimulation element renamed ScheduledExecution: a
modelDescription with only ScheduledExecution is all that inspect and the refusal need.
"""
from __future__ import annotations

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
    assert "cannot run: scheduled execution is not supported" in out
    assert "t_stop" in out and "steps" in out


@pytest.mark.parametrize("interface", ["auto", "co-simulation", "model-exchange"])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_run_refuses_it(scheduled, tmp_path, capsys, command, interface):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.01\n[components.m]\nfmu = "{scheduled}"\n'
                    f'interface = "{interface}"\n')
    assert main([command, str(path), *(["-o", str(tmp_path / "o.csv")] if command == "run" else [])]) == 2
    err = capsys.readouterr().err
    assert "offers FMI 3.0 scheduled execution only; scheduled execution is not supported" in err
    assert "load it" not in err and "interface =" not in err
