"""FMI lifecycle conformance: an FMU that ends the simulation (terminateSimulation) ends the run normally.

The test FMU tests/fmus/stopper counts its steps and asks to stop once its time reaches the parameter
t_stop (FMI 2.0: fmi2DoStep returns fmi2Discard and fmi2Terminated is true; FMI 3.0: fmi3DoStep sets
terminateSimulation). FMPy ends such a run with its last row at the time the FMU stopped; so must we,
in process and isolated, with exit code 0 and a note naming the component and the time.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from paths import TESTS

VERSIONS = ["2.0", "3.0"]


def _scenario(tmp_path: Path, fmu: Path, extra: str = "", experiment: str | None = None) -> Path:
    exp = experiment if experiment is not None else "[experiment]\nstop = 1.0\nstep = 0.01\n"
    path = tmp_path / "s.toml"
    path.write_text(exp + f'[components.m]\nfmu = "{fmu}"\nparameters = {{ t_stop = 0.3 }}\n' + extra)
    return path


@pytest.mark.parametrize("isolate", [False, True], ids=["in-process", "isolated"])
@pytest.mark.parametrize("version", VERSIONS)
def test_terminating_fmu_ends_the_run_normally(tmp_path, capsys, build_test_fmu, version, isolate):
    fmu = build_test_fmu("stopper", version)
    path = _scenario(tmp_path, fmu, "isolate = true\n" if isolate else "")
    csv = tmp_path / "out.csv"
    assert main(["run", str(path), "-o", str(csv), "--quiet"]) == 0
    out = capsys.readouterr()
    assert "component 'm' asked to end the simulation" in out.out
    assert "t = 0.3 s" in out.out
    assert "before the failure" not in out.err
    df = pd.read_csv(csv)
    assert len(df) == 31                                   # t = 0, 0.01, ..., 0.3: every row up to the end
    assert df["time"].iloc[-1] == pytest.approx(0.3, abs=1e-12)
    np.testing.assert_allclose(df["time"], np.arange(31) * 0.01, atol=1e-12)
    np.testing.assert_allclose(df["m.y"], df["time"], atol=1e-12)
    assert list(df["m.steps"]) == list(range(31))


@pytest.mark.parametrize("version", VERSIONS)
def test_termination_with_every_keeps_the_last_row(tmp_path, build_test_fmu, version):
    """`every = 7` would skip t = 0.3; the row at the termination time is kept anyway."""
    from cosim.formats.load import load_scenario

    fmu = build_test_fmu("stopper", version)
    sc = load_scenario(_scenario(tmp_path, fmu, '[output]\nevery = 7\n'))
    execution = sc.execution(csv=False)
    df = execution.run()
    assert execution.result.terminated == ("m", pytest.approx(0.3))
    np.testing.assert_allclose(df["time"], [0.0, 0.07, 0.14, 0.21, 0.28, 0.3], atol=1e-12)
    assert list(df["m.steps"]) == [0, 7, 14, 21, 28, 30]


def test_other_components_complete_the_last_step(tmp_path, build_test_fmu):
    """A component stepped after the terminating one still reaches the termination time."""
    lag = build_test_fmu("first_order_lag", "2.0")
    fmu = build_test_fmu("stopper", "3.0")
    path = tmp_path / "s.toml"
    path.write_text('connections = [{ from = "m.y", to = "lag.u", gain = 2.0 }]\n[experiment]\nstop = 1.0\nstep = 0.01\n'
                    f'[components.m]\nfmu = "{fmu}"\nparameters = {{ t_stop = 0.3 }}\n'
                    f'[components.lag]\nfmu = "{lag}"\n')
    csv = tmp_path / "out.csv"
    assert main(["run", str(path), "-o", str(csv), "--quiet"]) == 0
    df = pd.read_csv(csv)
    assert len(df) == 31 and df["time"].iloc[-1] == pytest.approx(0.3)
    assert df["lag.y"].iloc[-1] != df["lag.y"].iloc[-2]    # the lag stepped 0.29 -> 0.3 too


# only calls into components are component failures ---------------------------------------------------
BAD_INIT = '''
from cosim.core.python_component import PythonComponent


class BadInit(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("y", "output", 0.0)

    def exit_initialization(self):
        raise ValueError("no initial state")

    def do_step(self, t, h):
        pass
'''


def test_a_component_raising_in_initialisation_is_a_component_failure(tmp_path, capsys):
    (tmp_path / "bad.py").write_text(BAD_INIT)
    path = tmp_path / "s.toml"
    path.write_text('[experiment]\nstop = 1.0\nstep = 0.1\n[components.b]\nclass = "bad.py:BadInit"\n')
    for command in ("validate", "run"):
        assert main([command, str(path), *(["-o", str(tmp_path / "o.csv")] if command == "run" else [])]) == 1
        err = capsys.readouterr().err
        assert "error: component 'b': exit_initialization raised ValueError: no initial state" in err
        assert "internal error" not in err


def test_a_fault_of_the_engine_is_an_internal_error(tmp_path, capsys, monkeypatch, build_test_fmu):
    """A bug in the engine (here: applying the scheduled changes, made to fail) is not blamed on a component."""
    from cosim.master.manipulators import ScheduledChanges

    def broken_before_step(self, k):
        raise ZeroDivisionError("engine bug")

    monkeypatch.setattr(ScheduledChanges, "before_step", broken_before_step)
    path = _scenario(tmp_path, build_test_fmu("stopper", "2.0"))
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "error: internal error: ZeroDivisionError: engine bug" in err and "please report it" in err
    assert "component" not in err


def test_a_real_error_status_is_a_failure_with_one_time(tmp_path, capsys, build_test_fmu):
    """Discard without fmi2Terminated (the crasher, mode 6, from 0.5 s) fails, naming one time."""
    fmu = build_test_fmu("crasher", "2.0")
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.01\n[components.c]\nfmu = "{fmu}"\n'
                    'parameters = { mode = 6, fail_time = 0.5 }\n')
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 1
    err = capsys.readouterr().err
    first = next(line for line in err.splitlines() if line.startswith("error: "))
    assert "fmi2DoStep returned Discard without asking to terminate (fmi2Terminated is false)" in first
    engine, fmu_log = first.split("; FMU log: ")
    assert "t = " not in engine and fmu_log == "[Discard] crasher: step discarded at t = 0.5 at t = 0.49 s (step 49 of 100)"


@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
@pytest.mark.parametrize("version", VERSIONS)
def test_termination_from_model_outputs_in_both_interfaces(tmp_path, capsys, build_test_fmu, version, interface):
    """tests/fmus/deadline (x' = 1) asks to stop from model_outputs: in co-simulation through the step,
    in model exchange through completedIntegratorStep; either way the run ends at t = 0.3 s with x = 0.3."""
    fmu = build_test_fmu("deadline", version)
    path = _scenario(tmp_path, fmu, f'interface = "{interface}"\n')
    csv = tmp_path / "out.csv"
    assert main(["run", str(path), "-o", str(csv), "--quiet"]) == 0
    assert "component 'm' asked to end the simulation; the run ended normally at t = 0.3 s" in capsys.readouterr().out
    df = pd.read_csv(csv)
    np.testing.assert_allclose(df["time"], np.arange(31) * 0.01, atol=1e-12)
    np.testing.assert_allclose(df["m.x"], df["time"], atol=1e-9)


@pytest.mark.parametrize("version", VERSIONS)
def test_termination_during_initialisation_is_a_failure(tmp_path, capsys, build_test_fmu, version):
    """As in FMPy, an FMU that asks to stop before the first step (deadline, model exchange, t_stop = 0) fails."""
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.01\n[components.m]\nfmu = "{build_test_fmu("deadline", version)}"\n'
                    'interface = "model-exchange"\nparameters = { t_stop = 0.0 }\n')
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "error: component 'm' asked to end the simulation at t = 0 s during initialisation, before the first step" in err


# early return (FMI 3.0): the FMU is instantiated with earlyReturnAllowed = false --------------------------
@pytest.fixture(scope="module")
def decay(tmp_path_factory):
    from fmi.test_interop_fmi3_arrays import build_raw_fmu

    return build_raw_fmu(TESTS / "fmus_raw" / "array_decay", tmp_path_factory.mktemp("decay"))


def _decay_run(tmp_path: Path, decay: Path, parameters: str) -> tuple[int, str, pd.DataFrame]:
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\n[components.m]\nfmu = "{decay}"\n'
                    f"parameters = {{ {parameters} }}\n")
    csv = tmp_path / "out.csv"
    code = main(["run", str(path), "-o", str(csv), "--quiet"])
    return code, path.read_text(), pd.read_csv(csv)


def test_early_return_with_terminate_ends_at_last_successful_time(tmp_path, capsys, decay):
    """tests/fmus_raw/array_decay stops at t_end = 0.25 s inside the step 0.2 -> 0.3, returns early and asks to
    terminate: the last row is at lastSuccessfulTime, with the FMU's values there."""
    code, _, df = _decay_run(tmp_path, decay, "t_end = 0.25")
    assert code == 0
    assert "the run ended normally at t = 0.25 s (step 3 of 10)" in capsys.readouterr().out
    np.testing.assert_allclose(df["time"], [0.0, 0.1, 0.2, 0.25], atol=1e-15)
    np.testing.assert_allclose(df["m.x[0]"], np.exp(-df["time"]), rtol=1e-11)
    np.testing.assert_allclose(df["m.x[1]"], np.exp(-2.0 * df["time"]), rtol=1e-11)


def test_early_return_without_terminate_is_a_failure(tmp_path, capsys, decay):
    """Without terminateSimulation an early return breaks the standard (early return was not allowed)."""
    code, _, df = _decay_run(tmp_path, decay, "t_early = 0.25")
    assert code == 1
    err = capsys.readouterr().err
    assert ("component 'm': fmi3DoStep returned early (earlyReturn = true, lastSuccessfulTime = 0.25 s) although "
            "the importer did not allow early return (earlyReturnAllowed = false)") in err
    assert len(df) == 3   # t = 0, 0.1, 0.2: every row before the failing step


BAD_SET = '''
from cosim.core.python_component import PythonComponent


class Picky(PythonComponent):
    """Refuses negative inputs in its own set (a fault of the component's code)."""

    def __init__(self, name):
        super().__init__(name)
        self.declare("u", "input", 1.0)
        self.declare("y", "output", 0.0)

    def set(self, values):
        if any(v < 0 for v in values.values()):
            raise ValueError("negative input")
        super().set(values)

    def do_step(self, t, h):
        self.y = self.u


class Source(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("y", "output", -1.0)

    def do_step(self, t, h):
        pass
'''


def test_a_component_raising_in_its_own_set_is_named(tmp_path, capsys):
    """The initial transfer of a connection calls the target's set: its fault names the component and the variable."""
    (tmp_path / "picky.py").write_text(BAD_SET)
    path = tmp_path / "s.toml"
    path.write_text('connections = ["s.y -> p.u"]\n[experiment]\nstop = 1.0\nstep = 0.1\n'
                    '[components.s]\nclass = "picky.py:Source"\n[components.p]\nclass = "picky.py:Picky"\n')
    assert main(["validate", str(path)]) == 1
    err = capsys.readouterr().err
    assert "error: component 'p': setting 'u' = -1.0 raised ValueError: negative input" in err
