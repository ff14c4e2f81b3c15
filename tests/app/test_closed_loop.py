"""Short closed-loop runs through the engine and the plant FMUs: the loop tracks with bounded error."""

import numpy as np
import pytest

from cosim.master.simulation import run_scenario
from cosim.formats.load import load_scenario
from paths import ROOT

SCEN = ROOT / "scenarios"


def _run(name, stop=0.6, **overrides):
    return run_scenario(load_scenario(SCEN / name, overrides=overrides, stop_time=stop), csv=False)


def _err(df, signal="sensor.F_L_sample", t0=0.3):
    m = df["time"] >= t0
    return np.abs((df[signal] - df["reference.F_d"])[m].to_numpy())


@pytest.mark.parametrize("name", ["paper_smc_2hz.toml", "paper_rbf_2hz.toml", "paper_smc_10hz.toml",
                                  "paper_rbf_10hz.toml"])
def test_paper_scenarios_track_with_small_error(name):
    df = _run(name)
    e = _err(df)
    assert e.max() < 10.0                       # N, against a 200 N reference
    assert np.abs(df["controller.u"]).max() <= 0.01 + 1e-12
    # ideal sensing: the measurement is the load force
    assert np.allclose(df["sensor.F_meas"], df["sensor.F_L_sample"])


def test_rig_scenario_tracks_F_L_and_the_rod_force_differs_by_the_friction():
    df = _run("rig_smc_2hz.toml", **{"friction.enabled": False})      # the paper's choice: control F_L
    assert _err(df).max() < 20.0
    m = df["time"] >= 0.3
    friction = (df["sensor.F_L_sample"] - df["sensor.F_rod_sample"])[m]
    meas_err = (df["sensor.F_meas"] - df["reference.F_d"])[m]
    # the load cell sees F_L - F_f: its error is the friction plus noise (3 N rms) and quantisation
    assert np.std(meas_err + friction - (df["sensor.F_L_sample"] - df["reference.F_d"])[m]) < 5.0


def test_rig_runs_are_reproducible_byte_for_byte():
    a = _run("rig_rbf_2hz.toml", stop=0.2)
    b = _run("rig_rbf_2hz.toml", stop=0.2)
    assert a["sensor.F_meas"].to_numpy().tobytes() == b["sensor.F_meas"].to_numpy().tobytes()
    assert a["plant.F_L"].to_numpy().tobytes() == b["plant.F_L"].to_numpy().tobytes()


def test_gait_scenario_runs_and_tracks_after_the_transient():
    df = _run("gait_rbf.toml", stop=1.0, **{"friction.enabled": False})
    assert np.isfinite(df.to_numpy()).all()
    assert _err(df, t0=0.5).max() < 100.0      # N, against a reference of several hundred N
