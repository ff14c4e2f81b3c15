"""Python components exported as FMI 2.0 co-simulation FMUs (cosim.formats.fmu_export, PythonFMU), checked with fmpy."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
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


# two exports of one class in one process (issue 22, item 1) -------------------------------------------------
TWO = """
[experiment]
stop = 0.2
step = 1e-3
algorithm = "jacobi"
[components.slow]
class = "components.reference:SineReference"
parameters = { frequency = 2.0, amplitude = 100.0 }
[components.fast]
class = "components.reference:SineReference"
parameters = { frequency = 10.0, amplitude = 50.0 }
"""
SINES = {"slow": (2.0, 100.0), "fast": (10.0, 50.0)}
H = 1e-3


def _sine(name: str, t: np.ndarray) -> np.ndarray:
    """SineReference's F_d in a row at time t: the value it evaluated at the start of the step that ended at t."""
    frequency, amplitude = SINES[name]
    return amplitude * np.sin(2 * np.pi * frequency * np.maximum(t - H, 0.0))


@pytest.fixture(scope="module")
def two_sines(tmp_path_factory):
    """The two-sine scenario exported as an SSP with its Python components as FMUs, and those two FMUs."""
    from cosim.formats.load import load_scenario
    from cosim.formats.ssp_export import export_ssp

    folder = tmp_path_factory.mktemp("two")
    (folder / "two.toml").write_text(TWO)
    ssp = export_ssp(load_scenario(folder / "two.toml"), folder / "two.ssp", python_fmus=True)
    with zipfile.ZipFile(ssp) as zf:
        for name in SINES:
            (folder / f"{name}.fmu").write_bytes(zf.read(f"resources/{name}.fmu"))
    return ssp, {name: folder / f"{name}.fmu" for name in SINES}


def _both_in_fmpy(paths: dict[str, str]) -> dict[str, np.ndarray]:
    """Both FMUs in this process: one after the other through fmpy.simulate_fmu, then side by side through
    this engine's fmpy-based FMUComponent."""
    from fmpy import simulate_fmu

    out = {}
    for name, path in paths.items():
        result = simulate_fmu(path, stop_time=0.2, step_size=H, output_interval=H, output=["F_d"])
        out[f"fmpy {name}"] = np.column_stack([result["time"], result["F_d"]])
    system = System()
    for name, path in paths.items():
        system.add(FMUComponent(name, path))
    df = simulate(system, 0.0, 0.2, H)
    for name in paths:
        out[f"engine {name}"] = np.column_stack([df["time"], df[f"{name}.F_d"]])
    return out


def _libcosim_two(ssp: str) -> np.ndarray:
    from interop_tools import libcosim_ssp

    return libcosim_ssp(Path(ssp), H, 200, [(name, "F_d") for name in SINES])


def test_two_exports_of_one_class_have_their_own_module_and_parameters(two_sines):
    _, fmus = two_sines
    seen = {}
    for name, path in fmus.items():
        with zipfile.ZipFile(path) as zf:
            module = zf.read("resources/slavemodule.txt").decode()
            seen[name] = (module, json.loads(zf.read("resources/parameters.json")))
            md = read_model_description(str(path))
            assert module.endswith(md.guid.replace("-", "")) and md.modelName == "SineReferenceFMU"
        assert validate_fmu(str(path)) == []
    assert seen["slow"][0] != seen["fast"][0]
    assert seen["slow"][1] == {"frequency": 2.0, "amplitude": 100.0}
    assert seen["fast"][1] == {"frequency": 10.0, "amplitude": 50.0}


def test_two_exports_of_one_class_in_one_fmpy_process(two_sines):
    _, fmus = two_sines
    runs = isolated(_both_in_fmpy, {name: str(path) for name, path in fmus.items()})
    for key, rows in runs.items():
        name = key.split()[1]
        assert len(rows) == 201
        np.testing.assert_allclose(rows[:, 1], _sine(name, rows[:, 0]), rtol=0, atol=1e-9, err_msg=key)


def test_two_exports_of_one_class_through_cosim_run_of_the_ssp(two_sines, tmp_path):
    ssp, _ = two_sines
    out = tmp_path / "two.csv"
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(ssp), "-o", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    df = pd.read_csv(out)
    assert len(df) == 201
    for name in SINES:
        np.testing.assert_allclose(df[f"{name}.F_d"], _sine(name, df["time"].to_numpy()), rtol=0, atol=1e-9)


def test_two_exports_of_one_class_in_libcosim(two_sines):
    pytest.importorskip("libcosimpy")
    ssp, _ = two_sines
    rows = isolated(_libcosim_two, str(ssp))
    t = np.arange(1, 201) * H
    for j, name in enumerate(SINES):
        np.testing.assert_allclose(rows[:, j], _sine(name, t), rtol=0, atol=1e-9, err_msg=name)
