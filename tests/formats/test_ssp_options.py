"""SSP export keeps every component option and [output]; one output-location rule for TOML and SSP."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.core.errors import ConfigError
from cosim.formats.load import load_scenario
from cosim.formats.ssp_import import COMPONENT_OPTIONS, export_ssp, load_ssp
from paths import ROOT


LAGS = """
connections = ["a.y -> b.u"]
[experiment]
stop = 1.0
step = 0.05
[components.a]
fmu = "{fmu}"
interface = "model-exchange"
solver = {{ method = "DOP853", rtol = 1e-10, atol = 1e-12 }}
validate = false
parameters = {{ T = 0.25, K = 2.0, u = 1.5 }}
[components.b]
fmu = "{fmu}"
step_multiplier = 2
parameters = {{ T = 0.5 }}
[output]
variables = ["a.y", "b.y"]
every = 2
precision = 15
"""


@pytest.fixture
def lags(build_test_fmu, tmp_path: Path) -> Path:
    path = tmp_path / "lags.toml"
    path.write_text(LAGS.format(fmu=build_test_fmu("first_order_lag", "2.0")))
    return path


def _specs(sc) -> dict:
    keys = ("parameters", "step_multiplier", "input_approximation", *COMPONENT_OPTIONS)
    return {n: {k: getattr(s, k) for k in keys} for n, s in sc.components.items()}


def test_model_exchange_solver_and_output_survive_the_round_trip(lags: Path, tmp_path: Path) -> None:
    original = load_scenario(lags)
    package = export_ssp(original, tmp_path / "lags.ssp")
    imported = load_ssp(package)
    assert _specs(imported) == _specs(original)
    assert imported.components["a"].interface == "model-exchange"
    assert imported.components["a"].solver == {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12}
    assert (imported.output.variables, imported.output.every, imported.output.precision) == (["a.y", "b.y"], 2, 15)
    a = original.execution(csv=False).run()
    b = imported.execution(csv=False).run()
    assert list(b.columns) == ["time", "a.y", "b.y"]
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    t = a["time"].to_numpy()
    np.testing.assert_allclose(a["a.y"], 3.0 * (1 - np.exp(-t / 0.25)), rtol=0, atol=1e-8)   # integrated, not RK4


def test_the_imported_component_runs_through_the_integrator(lags: Path, tmp_path: Path) -> None:
    from cosim.fmi.model_exchange import MEComponent

    system = load_ssp(export_ssp(load_scenario(lags), tmp_path / "lags.ssp")).build()
    try:
        a = system.component("a")
        assert isinstance(a, MEComponent) and (a.solver, a.rtol, a.atol) == ("DOP853", 1e-10, 1e-12)
        assert not isinstance(system.component("b"), MEComponent)
    finally:
        for comp in system.components:
            comp.free()


def test_isolate_timeout_and_map_survive(lags: Path, tmp_path: Path) -> None:
    text = lags.read_text().replace("[components.b]\n", '[components.b]\nisolate = true\ntimeout = 5.0\n'
                                    'map = { gain = "K" }\n')
    path = tmp_path / "iso.toml"
    path.write_text(text)
    original = load_scenario(path)
    imported = load_ssp(export_ssp(original, tmp_path / "iso.ssp"))
    assert _specs(imported) == _specs(original)
    assert imported.components["b"].isolate is True and imported.components["b"].timeout == 5.0
    assert imported.components["b"].map == {"gain": ("K", None)}


def test_a_data_source_is_refused_with_its_name(tmp_path: Path) -> None:
    sc = load_scenario(ROOT / "scenarios" / "replay_valve_current.toml")
    with pytest.raises(ConfigError, match="'current' is a data source .*SSP 1.0 holds FMUs only"):
        export_ssp(sc, tmp_path / "x.ssp")


def test_output_goes_next_to_the_scenario_for_toml_and_ssp(lags: Path, tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    run = [sys.executable, "-m", "cosim.cli"]
    result = subprocess.run([*run, "export-ssp", str(lags), "-o", str(tmp_path / "pkg" / "lags.ssp")],
                            cwd=elsewhere, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    for scenario, csv in ((lags, tmp_path / "results" / "lags.csv"),
                          (tmp_path / "pkg" / "lags.ssp", tmp_path / "pkg" / "results" / "lags.csv")):
        result = subprocess.run([*run, "run", str(scenario), "--quiet"], cwd=elsewhere, capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        assert str(csv) in result.stdout
        assert list(pd.read_csv(csv).columns) == ["time", "a.y", "b.y"]
    assert not (elsewhere / "results").exists()
    toml, ssp = (pd.read_csv(p) for p in (tmp_path / "results" / "lags.csv", tmp_path / "pkg" / "results" / "lags.csv"))
    pd.testing.assert_frame_equal(toml, ssp)
