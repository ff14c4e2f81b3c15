"""--isolate-all isolates every FMU, co-simulation and model exchange (integrated in its worker process)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.fmi.isolation.proxy import IsolatedFMUComponent, IsolatedMEComponent
from patched_fmus import strip_co_simulation
from cosim.formats.load import load_scenario
from cosim.formats.ssp_import import export_ssp, load_ssp

SCENARIO = """
connections = ["cs.y -> me.u", "me.y -> auto_me.u"]
[experiment]
start = 0.0
stop = 0.5
step = 0.01
[components.cs]
fmu = "{lag}"
parameters = {{ u = 1.0, T = 0.1 }}
[components.me]
fmu = "{lag}"
interface = "model-exchange"
[components.auto_me]
fmu = "{me_only}"
"""


def _scenario(build_test_fmu, tmp_path: Path) -> Path:
    lag = build_test_fmu("first_order_lag", "2.0")
    me_only = strip_co_simulation(lag, tmp_path / "lag_me.fmu")
    path = tmp_path / "mixed.toml"
    path.write_text(SCENARIO.format(lag=lag, me_only=me_only))
    return path


def test_isolate_all_isolates_co_simulation_and_model_exchange(build_test_fmu, tmp_path: Path) -> None:
    path = _scenario(build_test_fmu, tmp_path)
    sc = load_scenario(path, isolate=True)
    assert {n: s.isolate for n, s in sc.components.items()} == {"cs": True, "me": True, "auto_me": True}
    assert not [n for n in sc.notes if "isolated" in n]
    system = sc.build()
    try:
        assert type(system.component("cs")) is IsolatedFMUComponent
        assert isinstance(system.component("me"), IsolatedMEComponent)
        assert isinstance(system.component("auto_me"), IsolatedMEComponent)
    finally:
        for comp in system.components:
            comp.free()
    ssp = load_ssp(export_ssp(load_scenario(path), tmp_path / "mixed.ssp"), isolate=True)
    assert {n: s.isolate for n, s in ssp.components.items()} == {"cs": True, "me": True, "auto_me": True}


def test_cli_run_with_isolate_all_equals_the_in_process_run(build_test_fmu, tmp_path: Path) -> None:
    path = _scenario(build_test_fmu, tmp_path)
    run = [sys.executable, "-m", "cosim.cli", "run", str(path), "--quiet"]
    isolated = subprocess.run([*run, "--isolate-all", "-o", str(tmp_path / "iso.csv")], capture_output=True, text=True)
    assert isolated.returncode == 0, isolated.stderr
    plain = subprocess.run([*run, "-o", str(tmp_path / "plain.csv")], capture_output=True, text=True)
    assert plain.returncode == 0, plain.stderr
    a, b = pd.read_csv(tmp_path / "iso.csv"), pd.read_csv(tmp_path / "plain.csv")
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    t = a["time"].to_numpy()
    np.testing.assert_allclose(a["cs.y"], 1.0 - np.exp(-t / 0.1), atol=1e-6)
    validate = subprocess.run([sys.executable, "-m", "cosim.cli", "validate", str(path), "--isolate-all"],
                              capture_output=True, text=True)
    assert validate.returncode == 0 and "not isolated" not in validate.stdout
