"""Python components exported as FMI 2.0 co-simulation FMUs (cosim.formats.fmu_export, PythonFMU), checked with fmpy."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.cli import main
from cosim.core.errors import ConfigError
from cosim.formats.fmu_export import export_component
from cosim.fmi.cosimulation import FMUComponent
from cosim.formats.scenario import ComponentSpec
from cosim.core.system import System
from cosim.master.simulation import simulate
from interop_tools import isolated

pytest.importorskip("pythonfmu")

SMC = "components.smc:SlidingModeController"
PARAMS = {"c": 2000.0, "K": 5.0e6, "u_max": 0.01}


@pytest.fixture(scope="module")
def smc_fmu(tmp_path_factory):
    return export_component(SMC, tmp_path_factory.mktemp("export") / "smc.fmu", parameters=PARAMS)


def test_exported_fmu_validates_and_declares_the_component(smc_fmu):
    assert validate_fmu(str(smc_fmu)) == []
    md = read_model_description(str(smc_fmu))
    native = ComponentSpec(name="smc", cls=SMC).create()
    variables = {v.name: v for v in md.modelVariables}
    assert set(variables) == set(native.variables)
    for name, var in native.variables.items():
        assert variables[name].causality == var.causality
        assert (variables[name].unit or "") == var.unit
    assert float(variables["K"].start) == PARAMS["K"]
    assert md.coSimulation is not None and md.fmiVersion == "2.0"


def _drive(component, n: int = 200, h: float = 1e-3):
    """The controller alone, fed a recorded-style input set: a 10 Hz force reference and a moving estimate."""
    t = np.arange(n) * h
    signals = {"F_d": 200 * np.sin(2 * np.pi * 10 * t), "F_d_dot": 200 * 2 * np.pi * 10 * np.cos(2 * np.pi * 10 * t),
               "F_hat": 150 * np.sin(2 * np.pi * 10 * (t - 0.004)), "xc_dot": 0.01 * np.cos(2 * np.pi * 3 * t)}
    component.instantiate()
    component.setup(0.0, n * h)
    component.enter_initialization()
    component.exit_initialization()
    out = []
    for k in range(n):
        component.set({key: float(v[k]) for key, v in signals.items()})
        component.do_step(k * h, h)
        out.append(component.get(["u", "s", "e"]))
    component.terminate()
    component.free()
    return np.array(out)


def _drive_fmu(path: str) -> np.ndarray:
    return _drive(FMUComponent("smc", path))


def _simulate_fmu(path: str):
    system = System()
    system.add(FMUComponent("ref", path))
    return simulate(system, 0.0, 0.1, 1e-3)


def test_exported_fmu_gives_the_native_outputs(smc_fmu):
    """Loaded through fmpy (FMUComponent), the FMU's outputs equal the Python class's, bit for bit."""
    native = ComponentSpec(name="smc", cls=SMC, parameters=dict(PARAMS)).create()
    ref = _drive(native)
    got = isolated(_drive_fmu, str(smc_fmu))
    np.testing.assert_array_equal(got, ref)
    assert np.ptp(ref[:, 0]) > 0


def test_cli_export_fmu(tmp_path):
    out = tmp_path / "ref.fmu"
    assert main(["export-fmu", "components.reference:SineReference", "-o", str(out), "--set", "amplitude=50.0"]) == 0
    df = isolated(_simulate_fmu, str(out))
    native = System()
    native.add(ComponentSpec(name="ref", cls="components.reference:SineReference",
                             parameters={"amplitude": 50.0}).create())
    np.testing.assert_array_equal(df.to_numpy(), simulate(native, 0.0, 0.1, 1e-3).to_numpy())
    assert np.abs(df["ref.F_d"]).max() > 10


def test_export_refuses_non_components(tmp_path):
    with pytest.raises(ConfigError, match="not a cosim Component"):
        export_component("pathlib:Path", tmp_path / "x.fmu")
    with pytest.raises(ConfigError, match="must read"):
        export_component("components.smc", tmp_path / "x.fmu")
