"""The plant FMUs driven by a recorded input in three masters: this engine, libcosim and fmpy.simulate_fmu.

The input is recorded from the closed SMC loop (scenarios/paper_smc_10hz.toml, 0.2 s): the valve current
and piston velocity for the servo, the rod force for the shank. Each master holds sample k over step k.
With the same binary and the same input sequence the masters must agree to rounding: the tolerance is
1e-9 relative to the signal's range (libcosim and fmpy), and FMI 2.0 / 3.0 builds agree bit for bit.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cosim.core.python_component import PythonComponent
from cosim.master.execution import Execution
from cosim.fmi.cosimulation import FMUComponent
from cosim.formats.load import load_scenario
from cosim.core.system import System
from cosim.master.simulation import simulate
from fmus.build import builtin_fmu
from interop_tools import fmpy_fmu, libcosim_fmu
from paths import ROOT

STEP = 1e-3
SERVO_OUT = ["F_L", "F_f", "F_rod", "x_v", "p_L", "q_L"]
SHANK_OUT = ["phi", "phi_dot", "x_c", "xc_dot", "l", "M", "xc_ddot"]


class Player(PythonComponent):
    """Plays a recorded table: outputs sample k from t_k until t_k+1."""

    def __init__(self, name: str, table: dict[str, np.ndarray]) -> None:
        super().__init__(name)
        self.table = table
        for key in table:
            self.declare(key, "output", float(table[key][0]))
        self.k = 0

    def do_step(self, t: float, h: float) -> None:
        self.k += 1
        for key, values in self.table.items():
            setattr(self, key, float(values[min(self.k, len(values) - 1)]))


@pytest.fixture(scope="module")
def recording() -> dict[str, np.ndarray]:
    sc = load_scenario(ROOT / "scenarios" / "paper_smc_10hz.toml", stop_time=0.2)
    df = Execution(sc.build(), sc.experiment, record=["controller.u", "shank.xc_dot", "plant.F_rod"]).run()
    return {"u": df["controller.u"].to_numpy()[:-1], "xc_dot": df["shank.xc_dot"].to_numpy()[:-1],
            "F_cyl": df["plant.F_rod"].to_numpy()[:-1]}


def engine(fmu: Path, inputs: dict[str, np.ndarray], outputs: list[str]) -> np.ndarray:
    system = System()
    system.add(Player("rec", inputs))
    system.add(FMUComponent("fmu", fmu))
    for key in inputs:
        system.connect(f"rec.{key}", f"fmu.{key}")
    n = len(next(iter(inputs.values())))
    df = simulate(system, 0.0, n * STEP, STEP, "jacobi", record=[f"fmu.{o}" for o in outputs])
    return df[[f"fmu.{o}" for o in outputs]].to_numpy()[1:]


CASES = {"hydraulic_servo": (("u", "xc_dot"), SERVO_OUT), "shank": (("F_cyl",), SHANK_OUT)}


def _close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-9) -> None:
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    err = (np.abs(a - b) / scale).max()
    assert err <= rtol, f"largest error {err:.3g} of the signal range"


@pytest.mark.parametrize("model", CASES)
def test_plant_in_libcosim_matches_engine(recording, model):
    inputs, outputs = CASES[model]
    fmu = builtin_fmu(model, "2.0")
    table = {k: recording[k] for k in inputs}
    ours = engine(fmu, table, outputs)
    _close(libcosim_fmu(fmu, STEP, table, outputs), ours)
    assert np.ptp(ours, axis=0).max() > 0   # the signals move


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model", CASES)
def test_plant_in_fmpy_simulate_fmu_matches_engine(recording, model, version):
    inputs, outputs = CASES[model]
    fmu = builtin_fmu(model, version)
    table = {k: recording[k] for k in inputs}
    _close(fmpy_fmu(fmu, STEP, table, outputs), engine(fmu, table, outputs))


@pytest.mark.parametrize("model", CASES)
def test_plant_fmi2_and_fmi3_validate_and_agree(recording, model):
    inputs, outputs = CASES[model]
    table = {k: recording[k] for k in inputs}
    results = {}
    for version in ("2.0", "3.0"):
        fmu = builtin_fmu(model, version)
        assert validate_fmu(str(fmu)) == []
        results[version] = engine(fmu, table, outputs)
    np.testing.assert_array_equal(results["2.0"], results["3.0"])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_plant_as_model_exchange_matches_co_simulation(recording, version):
    """The servo's ME interface integrated by cosim.fmi.model_exchange (LSODA, rtol 1e-8) against its own RK4 CS
    interface (20 sub-steps per ms): two integrators of the same equations agree to 1e-5 of the range."""
    from cosim.fmi.model_exchange import MEComponent

    fmu = builtin_fmu("hydraulic_servo", version)
    table = {k: recording[k][:100] for k in ("u", "xc_dot")}
    system = System()
    system.add(Player("rec", table))
    system.add(MEComponent("fmu", fmu, rtol=1e-8, atol=1e-6))
    for key in table:
        system.connect(f"rec.{key}", f"fmu.{key}")
    me = simulate(system, 0.0, 0.1, STEP, "jacobi")[[f"fmu.{o}" for o in ("F_L", "x_v")]].to_numpy()[1:]
    cs_system = System()
    cs_system.add(Player("rec", table))
    cs_system.add(FMUComponent("fmu", fmu, parameters={"n_substeps": 20}))
    for key in table:
        cs_system.connect(f"rec.{key}", f"fmu.{key}")
    cs = simulate(cs_system, 0.0, 0.1, STEP, "jacobi")[[f"fmu.{o}" for o in ("F_L", "x_v")]].to_numpy()[1:]
    _close(me, cs, rtol=1e-5)
