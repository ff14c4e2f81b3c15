"""SSP 1.0 export and import (cosim.formats.ssp_import): package layout, round trips, foreign packages, errors, libcosim runs."""
from __future__ import annotations

import dataclasses
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.core.errors import ConfigError
from cosim.formats.load import load_scenario
from cosim.formats.ssp_import import NS, export_ssp, load_ssp
from interop_tools import isolated, libcosim_ssp
from paths import ROOT


PAIR = """
connections = ["plant.F_rod -> shank.F_cyl", "shank.xc_dot -> plant.xc_dot"]
[experiment]
stop = 0.3
step = 1e-3
algorithm = "{algorithm}"
[components.plant]
config = "{root}/components/hydraulic_servo.toml"
parameters = {{ u = 0.002, F_c = 3.0 }}
[components.shank]
config = "{root}/components/shank.toml"
"""


@pytest.fixture
def pair(tmp_path):
    def make(algorithm: str = "jacobi") -> Path:
        path = tmp_path / f"pair_{algorithm}.toml"
        path.write_text(PAIR.format(root=ROOT, algorithm=algorithm))
        return path
    return make


def _run(path, **kw):
    return load_scenario(path, **kw).execution(csv=False).run()


@pytest.mark.parametrize("values", ["inline", "ssv"])
def test_export_layout(pair, tmp_path, values):
    out = export_ssp(load_scenario(pair()), tmp_path / "pair.ssp", parameter_values=values)
    with zipfile.ZipFile(out) as zf:
        names = set(zf.namelist())
        ssd = ET.fromstring(zf.read("SystemStructure.ssd"))
        assert {"resources/hydraulic_servo.fmu", "resources/shank.fmu"} <= names
        if values == "ssv":
            assert {"resources/plant.ssv", "resources/shank.ssv"} <= names
            pset = ET.fromstring(zf.read("resources/plant.ssv"))
            assert pset.tag == f"{{{NS['ssv']}}}ParameterSet"
    assert ssd.get("version") == "1.0"
    comps = {c.get("name"): c for c in ssd.findall("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert set(comps) == {"plant", "shank"}
    kinds = {c.get("name"): c.get("kind") for c in comps["plant"].findall("ssd:Connectors/ssd:Connector", NS)}
    assert kinds["u"] == "input" and kinds["F_rod"] == "output" and kinds["beta"] == "parameter"
    unit = comps["plant"].find("ssd:Connectors/ssd:Connector[@name='F_rod']/ssc:Real", NS).get("unit")
    assert unit == "N"
    conns = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in ssd.findall("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert conns == [("plant", "F_rod", "shank", "F_cyl"), ("shank", "xc_dot", "plant", "xc_dot")]
    de = ssd.find("ssd:DefaultExperiment", NS)
    assert (float(de.get("startTime")), float(de.get("stopTime"))) == (0.0, 0.3)
    step = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == 1e-3


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("values", ["inline", "ssv"])
def test_round_trip_reproduces_the_scenario_exactly(pair, tmp_path, algorithm, values):
    scenario = pair(algorithm)
    out = export_ssp(load_scenario(scenario), tmp_path / "pair.ssp", parameter_values=values)
    imported = load_scenario(out)
    assert imported.experiment == load_scenario(scenario).experiment
    assert imported.components["plant"].parameters["F_c"] == 3.0
    a, b = _run(scenario), _run(out)
    np.testing.assert_array_equal(a.to_numpy(), b[a.columns].to_numpy())


def test_cli_export_and_run(pair, tmp_path, capsys):
    out = tmp_path / "pair.ssp"
    assert main(["export-ssp", str(pair()), "-o", str(out)]) == 0
    csv = tmp_path / "run.csv"
    assert main(["run", str(out), "-o", str(csv), "--quiet"]) == 0
    assert main(["validate", str(out)]) == 0
    import pandas as pd
    ref = _run(pair())
    np.testing.assert_allclose(pd.read_csv(csv)["shank.phi"], ref["shank.phi"], rtol=1e-11, atol=1e-15)


def test_mapped_component_is_exported_under_fmu_names(tmp_path):
    from fmus.renamed import external_servo_fmu

    fmu = external_servo_fmu("2.0", tmp_path / "ext")
    scenario = tmp_path / "ext.toml"
    scenario.write_text(textwrap.dedent(f"""
        connections = ["plant.F_rod -> shank.F_cyl", "shank.xc_dot -> plant.xc_dot"]
        [experiment]
        stop = 0.1
        step = 1e-3
        algorithm = "jacobi"
        [components.plant]
        fmu = "{fmu}"
        parameters = {{ u = 0.002, beta = 1.6e9 }}
        map = {{ u = "valve.current", xc_dot = "piston.velocity", F_rod = "rod.force", beta = "oil.bulk_modulus" }}
        [components.shank]
        config = "{ROOT}/components/shank.toml"
        """))
    out = export_ssp(load_scenario(scenario), tmp_path / "ext.ssp")
    ssd = zipfile.ZipFile(out).read("SystemStructure.ssd").decode()
    assert 'startConnector="rod.force"' in ssd and '<ssv:Parameter name="oil.bulk_modulus">' in ssd
    imported = load_ssp(out)   # the stored map renames the FMU's names back to the scenario's
    assert imported.components["plant"].parameters == {"u": 0.002, "beta": 1.6e9}
    assert imported.components["plant"].map == load_scenario(scenario).components["plant"].map
    assert imported.connections[0]["from"] == "plant.F_rod"
    a, b = _run(scenario), _run(out)
    np.testing.assert_array_equal(a["shank.phi"].to_numpy(), b["shank.phi"].to_numpy())


FOREIGN = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="lags">
  <ssd:System name="root">
    <ssd:Elements>
      <ssd:Component name="a" source="resources/lag.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="params/a.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="b" source="resources/lag.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="b">
                <ssv:Parameters>
                  <ssv:Parameter name="T"><ssv:Real value="0.2"/></ssv:Parameter>
                  <ssv:Parameter name="n_substeps"><ssv:Integer value="20"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="b" startConnector="y" endElement="a" endConnector="u"/>
      <ssd:Connection startElement="a" startConnector="y" endElement="b" endConnector="u">
        <ssc:LinearTransformation factor="-1.0" offset="0.0"/>
      </ssd:Connection>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="2.0"/>
</ssd:SystemStructureDescription>
"""
A_SSV = """<?xml version="1.0"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="a">
  <ssv:Parameters>
    <ssv:Parameter name="T"><ssv:Real value="0.5"/></ssv:Parameter>
    <ssv:Parameter name="y0"><ssv:Real value="1.0"/></ssv:Parameter>
    <ssv:Parameter name="n_substeps"><ssv:Integer value="20"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def test_foreign_package_two_lags_against_the_exact_solution(build_test_fmu, tmp_path):
    """A hand-written SSP in another tool's style (no type attribute, .ssv file, linear transformation, no step:
    the FMU's default step is used) runs the coupled lags; Jacobi with ZOH is first order in the step."""
    from scipy.linalg import expm

    ssp = tmp_path / "lags.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", FOREIGN)
        zf.writestr("params/a.ssv", A_SSV)
        zf.write(build_test_fmu("first_order_lag", "2.0"), "resources/lag.fmu")
    sc = load_scenario(ssp)
    assert sc.experiment.step == 0.01 and sc.experiment.algorithm == "jacobi"
    df = _run(ssp)
    exact = expm(np.array([[-2.0, 2.0], [-5.0, -5.0]]) * 2.0) @ [1.0, 0.0]
    err = np.abs(df.iloc[-1][["a.y", "b.y"]].to_numpy() - exact).max()
    df_half = load_ssp(ssp, step=0.005).execution(csv=False).run()
    err_half = np.abs(df_half.iloc[-1][["a.y", "b.y"]].to_numpy() - exact).max()
    assert err < 0.02 and 1.8 < err / err_half < 2.2


def test_export_errors(tmp_path):
    sc = load_scenario(ROOT / "scenarios" / "paper_smc_10hz.toml")
    with pytest.raises(ConfigError, match="Python component"):
        export_ssp(sc, tmp_path / "x.ssp")
    with_events = dataclasses.replace(sc, events=[object()])
    with pytest.raises(ConfigError, match="no timed events"):
        export_ssp(with_events, tmp_path / "x.ssp")


def test_import_errors(tmp_path, build_test_fmu):
    def package(ssd: str, name: str = "bad.ssp", ssv: bool = True) -> Path:
        path = tmp_path / name
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            if ssv:
                zf.writestr("params/a.ssv", A_SSV)
            zf.write(build_test_fmu("first_order_lag", "2.0"), "resources/lag.fmu")
        return path

    nested = FOREIGN.replace('<ssd:Component name="b"', '<ssd:System/><ssd:Component name="b"')
    with pytest.raises(ConfigError, match="<ssd:System>: attribute 'name' is missing"):
        load_ssp(package(nested, "nested.ssp"))
    missing = FOREIGN.replace('source="resources/lag.fmu" type', 'source="resources/none.fmu" type')
    with pytest.raises(ConfigError, match="not found in the package"):
        load_ssp(package(missing, "missing.ssp"))
    with pytest.raises(ConfigError, match="parameter file 'params/a.ssv' not found"):
        load_ssp(package(FOREIGN, "nossv.ssp", ssv=False))
    with pytest.raises(ConfigError, match="not well-formed"):
        load_ssp(package("<ssd:", "broken.ssp"))


def test_pair_ssp_in_libcosim_matches_cosim_run(pair, tmp_path):
    """libcosim's fixed-step master is Jacobi: our Jacobi run of the scenario and libcosim's run of the
    exported package agree to 1e-10 of each signal's range."""
    scenario = pair("jacobi")
    out = export_ssp(load_scenario(scenario), tmp_path / "pair.ssp")
    ref = _run(scenario)
    signals = [("plant", "F_L"), ("plant", "F_rod"), ("plant", "x_v"), ("shank", "phi"), ("shank", "xc_dot")]
    theirs = libcosim_ssp(out, 1e-3, 300, signals)
    ours = ref[[f"{c}.{v}" for c, v in signals]].to_numpy()[1:]
    assert np.abs(theirs - ours).max(axis=0) / np.abs(ours).max(axis=0) == pytest.approx(0, abs=1e-10)


LOOP_SIGNALS = [("plant", "F_L"), ("controller", "u"), ("observer", "F_hat"), ("shank", "phi")]


def _run_loop_package(path: str):
    """This engine's and libcosim's runs of the loop package (in a child process: it loads PythonFMU FMUs)."""
    return load_scenario(Path(path)).execution(csv=False).run(), libcosim_ssp(Path(path), 1e-3, 100, LOOP_SIGNALS)


def test_whole_loop_with_python_fmus_in_libcosim(tmp_path):
    """The closed SMC loop with its four Python components exported as PythonFMU FMUs: the package runs in
    this engine bit for bit like the TOML scenario, and in libcosim to 1e-9 of each signal's range."""
    pytest.importorskip("pythonfmu")
    pytest.importorskip("libcosimpy")
    sc = load_scenario(ROOT / "scenarios" / "paper_smc_10hz.toml", stop_time=0.1, compiled=False)
    sc.experiment = dataclasses.replace(sc.experiment, algorithm="jacobi")
    out = export_ssp(sc, tmp_path / "loop.ssp", python_fmus=True)
    ref = sc.execution(csv=False).run()
    ours, theirs = isolated(_run_loop_package, str(out))
    np.testing.assert_array_equal(ref.to_numpy(), ours[ref.columns].to_numpy())
    mine = ref[[f"{c}.{v}" for c, v in LOOP_SIGNALS]].to_numpy()[1:]
    assert (np.abs(theirs - mine).max(axis=0) / np.abs(mine).max(axis=0)).max() < 1e-9
