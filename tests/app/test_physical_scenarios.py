"""scenarios/*_physical.toml: the paper's simulation and rig cases with the physical plant (fmus/servo_cylinder) in place of the
reduced one, everything else equal; and the loop on it records what the reduced plant cannot show."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

from cosim.formats.load import load_scenario
from cosim.master.simulation import run_scenario
from paths import ROOT

SCEN = ROOT / "scenarios"
CASES = ["paper_smc_2hz", "paper_smc_10hz", "paper_rbf_2hz", "paper_rbf_10hz",
         "rig_smc_2hz", "rig_smc_10hz", "rig_rbf_2hz", "rig_rbf_10hz"]
EXTRA_OUTPUTS = ["plant.p_1", "plant.p_2", "plant.valid"]


def _common(d: dict) -> dict:
    d["components"]["plant"].pop("config")
    d["output"].pop("csv")
    d["output"]["variables"] = [v for v in d["output"]["variables"] if v not in EXTRA_OUTPUTS]
    return d


@pytest.mark.parametrize("case", CASES)
def test_physical_scenario_is_the_paper_case_with_the_physical_plant(case: str) -> None:
    physical = tomllib.loads((SCEN / f"{case}_physical.toml").read_text())
    assert physical["components"]["plant"]["config"] == "../components/servo_cylinder.toml"
    assert physical["output"]["csv"] == f"../results/{case}_physical.csv"
    assert set(EXTRA_OUTPUTS) <= set(physical["output"]["variables"])
    reduced = tomllib.loads((SCEN / f"{case}.toml").read_text())
    assert _common(physical) == _common(reduced), (
        f"{case}_physical.toml differs from {case}.toml beyond the plant's config and outputs")


def test_the_physical_config_is_the_reduced_parameter_set() -> None:
    """Same Table 1 values under the same names, so swapping the config changes the plant's structure only."""
    read = lambda name: tomllib.loads((ROOT / "components" / name).read_text())["parameters"]
    reduced, physical = read("hydraulic_servo.toml"), read("servo_cylinder.toml")
    assert {k: physical[k] for k in reduced} == reduced


def test_paper_smc_on_the_physical_plant() -> None:
    """The loop runs on the two-pressure plant: p_1 + p_2 leaves p_s (Eq 9 does not hold), F_L = A1 p_1 - A2 p_2,
    the pressures stay valid, and the design-model controller tracks far worse than on the reduced plant."""
    run = lambda name: run_scenario(load_scenario(SCEN / name, stop_time=0.6), csv=False)
    df = run("paper_smc_2hz_physical.toml")
    A1, A2, p_s = 3.25e-4, 2.10e-4, 6.0e6
    np.testing.assert_allclose(df["plant.F_L"], A1 * df["plant.p_1"] - A2 * df["plant.p_2"], rtol=0, atol=1e-6)
    assert np.abs(df["plant.p_1"] + df["plant.p_2"] - p_s).max() > 1e5
    assert df["plant.valid"].min() == 1.0
    m = df["time"] >= 0.3
    err = lambda d: np.abs((d["sensor.F_L_sample"] - d["reference.F_d"])[m]).max()
    assert err(df) > 5 * err(run("paper_smc_2hz.toml"))
