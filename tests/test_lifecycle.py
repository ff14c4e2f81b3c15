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
    from cosim.scenario import load_scenario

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
