"""scenarios/gait_smc.toml is gait_rbf.toml with the SMC: the tuned comparison judges both on the same loop."""
import tomllib
from pathlib import Path
from paths import ROOT

SCEN = ROOT / "scenarios"


def _without_controller(path: Path) -> dict:
    d = tomllib.loads(path.read_text())
    d["components"].pop("controller")
    d["output"].pop("csv")
    d["output"]["variables"] = [v for v in d["output"]["variables"] if v != "controller.K"]
    return d


def test_gait_smc_is_gait_rbf_with_the_smc():
    smc = tomllib.loads((SCEN / "gait_smc.toml").read_text())
    assert smc["components"]["controller"] == {"config": "../components/smc.toml"}
    assert _without_controller(SCEN / "gait_smc.toml") == _without_controller(SCEN / "gait_rbf.toml"), (
        "gait_smc.toml differs from gait_rbf.toml beyond the controller: copy gait_rbf.toml and set "
        "[components.controller] config = \"../components/smc.toml\" (and drop controller.K from [output])")
