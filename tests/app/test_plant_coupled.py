"""The two plant FMUs coupled at the rod port, against the monolithic reference (docs/model.md, Verification).

hydraulic_servo.F_rod -> shank.F_cyl and shank.xc_dot -> hydraulic_servo.xc_dot, driven by
u(t) = 2 mA sin(2 pi 2 t), for communication steps of 1, 0.5 and 0.1 ms with Gauss-Seidel and Jacobi.
Run this file as a script to print the error table of docs/model.md.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd
import pytest

import reference_plant as ref
from cosim.core.python_component import PythonComponent
from cosim.fmi.cosimulation import FMUComponent
from cosim.core.system import System
from cosim.master.simulation import simulate
from fmus.build import builtin_fmu
from plant_fmus import Slave, build

AMPLITUDE, FREQUENCY, STOP = 2e-3, 2.0, 1.0
REF_DT = 1e-4                       # reference samples: every co-simulation step is a multiple of it
STEPS = (1e-3, 5e-4, 1e-4)
ALGORITHMS = ("gauss-seidel", "jacobi")
# GS at 1 ms, the scenarios' setting: measured 4.67 N (0.48 % of the 975 N peak) and 4.1e-4 rad
TOL_GS_1MS = {"hydraulic_servo.F_L": 6.0, "shank.phi": 6e-4}


class SineCommand(PythonComponent):
    """u = amplitude sin(2 pi f t) [A], output valid at each communication point (t + h after a step)."""

    def __init__(self, name: str = "command") -> None:
        super().__init__(name)
        self.declare("amplitude", "parameter", AMPLITUDE, unit="A", description="Command amplitude")
        self.declare("frequency", "parameter", FREQUENCY, unit="Hz", description="Command frequency")
        self.declare("u", "output", 0.0, unit="A", description="Valve command current")

    def _value(self, t: float) -> float:
        return self.amplitude * math.sin(2.0 * math.pi * self.frequency * t)

    def exit_initialization(self) -> None:
        self.u = self._value(0.0)

    def do_step(self, t: float, h: float) -> None:
        self.u = self._value(t + h)


def cosimulate(step: float, algorithm: str, stop: float = STOP, valve_first: bool = False) -> pd.DataFrame:
    """The coupled plant on the cosim engine; inside the loop the shank steps first unless `valve_first`.

    Shank first is the consistent Gauss-Seidel order: the valve then evaluates F_rod = F_L - F_f(xc_dot) with
    the xc_dot of the same instant. Valve first leaves the friction one step behind the velocity.
    """
    system = System()
    system.add(SineCommand())
    system.add(FMUComponent("shank", builtin_fmu("shank"), parameters=ref.shank_defaults()))
    system.add(FMUComponent("hydraulic_servo", builtin_fmu("hydraulic_servo"),
                            parameters=ref.hydraulic_defaults()))
    system.order = ["hydraulic_servo", "shank"] if valve_first else ["shank", "hydraulic_servo"]
    system.connect("command.u", "hydraulic_servo.u")
    system.connect("hydraulic_servo.F_rod", "shank.F_cyl")
    system.connect("shank.xc_dot", "hydraulic_servo.xc_dot")
    return simulate(system, start=0.0, stop=stop, step=step, algorithm=algorithm,
                    record=["shank.*", "hydraulic_servo.F_L", "hydraulic_servo.F_rod"])


def fmpy_loop(step: float, stop: float = STOP) -> pd.DataFrame:
    """The same coupling by hand with fmpy, textbook Jacobi: every output is read after the previous step
    (so F_rod carries the friction of the previous xc_dot input), then every input is set, then both step."""
    n = int(round(stop / step))
    rows = np.empty((n + 1, 4))
    with Slave(build("hydraulic_servo"), ref.hydraulic_defaults()) as hyd, \
            Slave(build("shank"), ref.shank_defaults()) as shank:
        xc_dot, phi = shank.get(["xc_dot", "phi"])
        hyd.set({"xc_dot": xc_dot})
        for k in range(n + 1):
            t = k * step
            xc_dot, phi = shank.get(["xc_dot", "phi"])
            F_rod, F_L = hyd.get(["F_rod", "F_L"])
            rows[k] = t, F_L, F_rod, phi
            if k < n:
                hyd.set({"u": AMPLITUDE * math.sin(2 * math.pi * FREQUENCY * t), "xc_dot": xc_dot})
                shank.set({"F_cyl": F_rod})
                hyd.step(t, step)
                shank.step(t, step)
    return pd.DataFrame(rows, columns=["time", "hydraulic_servo.F_L", "hydraulic_servo.F_rod", "shank.phi"])


def held_command(step: float, lead: int) -> Callable[[float], float]:
    """The command as the co-simulation applies it: u(t_k + lead*h) held over [t_k, t_k + h)."""
    f = ref.sine_command(AMPLITUDE, FREQUENCY)
    return lambda t: f((math.floor(t / step + 1e-9) + lead) * step)


def max_errors(df: pd.DataFrame, reference: pd.DataFrame, columns=("hydraulic_servo.F_L", "shank.phi")) -> dict:
    idx = np.rint(df["time"].to_numpy() / REF_DT).astype(int)
    return {c: float(np.abs(df[c].to_numpy() - reference[c].to_numpy()[idx]).max()) for c in columns}


@pytest.fixture(scope="module")
def reference() -> pd.DataFrame:
    return ref.solve_monolithic(ref.sine_command(AMPLITUDE, FREQUENCY), np.linspace(0.0, STOP, 10001))


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, float], pd.DataFrame]:
    return {(a, h): cosimulate(h, a) for a in ALGORITHMS for h in STEPS}


def test_reference_solvers_agree() -> None:
    """The piecewise (stick/slip) monolithic solution does not depend on the solver."""
    t = np.linspace(0.0, 0.5, 5001)
    u = ref.sine_command(AMPLITUDE, FREQUENCY)
    a = ref.solve_monolithic(u, t, method="LSODA")
    b = ref.solve_monolithic(u, t, method="Radau")
    assert max_errors(b, a)["hydraulic_servo.F_L"] < 1e-4
    assert max_errors(b, a)["shank.phi"] < 1e-9


def test_sampled_loop_reference() -> None:
    """reference_plant.simulate_sampled (for closed-loop experiments) holds u_k exactly like a 1 kHz DAC."""
    f = ref.sine_command(AMPLITUDE, FREQUENCY)
    df = ref.simulate_sampled(lambda t, out: f(t), 1e-3, 0.1)
    held = ref.solve_monolithic(held_command(1e-3, 0), np.linspace(0.0, 0.1, 1001))
    err = max_errors(df, held)
    assert err["hydraulic_servo.F_L"] < 1e-4 and err["shank.phi"] < 1e-9
    assert df["hydraulic_servo.u"].iloc[37] == f(0.037)


def test_gauss_seidel_1ms_within_tolerance(runs, reference) -> None:
    err = max_errors(runs[("gauss-seidel", 1e-3)], reference)
    for column, tol in TOL_GS_1MS.items():
        assert err[column] < tol, (column, err[column])
    assert reference["hydraulic_servo.F_L"].abs().max() > 900.0      # the test moves the plant hard


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_first_order_convergence(runs, reference, algorithm: str) -> None:
    e = [max_errors(runs[(algorithm, h)], reference) for h in STEPS]
    for column in ("hydraulic_servo.F_L", "shank.phi"):
        assert e[1][column] < 0.65 * e[0][column]
        assert e[2][column] < 0.15 * e[0][column]
        assert e[2][column] < 0.2 * TOL_GS_1MS[column]


def test_engine_matches_hand_written_fmpy_loop(runs) -> None:
    """The engine's Jacobi step is the plain fmpy loop (with the command taken at each step's start)."""
    loop = fmpy_loop(1e-3)
    df = runs[("jacobi", 1e-3)]
    np.testing.assert_allclose(df["hydraulic_servo.F_L"].to_numpy(), loop["hydraulic_servo.F_L"].to_numpy(),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(df["shank.phi"].to_numpy(), loop["shank.phi"].to_numpy(), rtol=0, atol=1e-12)


def test_power_balance_of_the_coupling(runs) -> None:
    """F_rod xc_dot (cylinder power) equals M F_cyl phi_dot (joint power) at the recorded points."""
    df = runs[("gauss-seidel", 1e-3)]
    p_cyl = df["hydraulic_servo.F_rod"] * df["shank.xc_dot"]
    p_joint = df["shank.M"] * df["hydraulic_servo.F_rod"] * df["shank.phi_dot"]
    np.testing.assert_allclose(p_cyl, p_joint, rtol=1e-12, atol=1e-9)


def test_component_configs_in_a_scenario(tmp_path, runs) -> None:
    """components/*.toml load through a scenario and give the same run as the parameters set in code."""
    from cosim.formats.load import load_scenario

    scenario = tmp_path / "plant.toml"
    scenario.write_text(f"""
connections = ["command.u -> hydraulic_servo.u", "hydraulic_servo.F_rod -> shank.F_cyl",
               "shank.xc_dot -> hydraulic_servo.xc_dot"]
[experiment]
start = 0.0
stop = 0.2
step = 1e-3
algorithm = "gauss-seidel"
order = ["shank", "hydraulic_servo"]
[components.command]
class = "app.test_plant_coupled:SineCommand"
[components.shank]
config = "{ref.ROOT / 'components' / 'shank.toml'}"
[components.hydraulic_servo]
config = "{ref.ROOT / 'components' / 'hydraulic_servo.toml'}"
[output]
variables = ["shank.phi", "hydraulic_servo.F_L"]
""")
    df = load_scenario(scenario).execution(csv=False).run()
    expected = runs[("gauss-seidel", 1e-3)].iloc[:len(df)]
    np.testing.assert_array_equal(df["shank.phi"].to_numpy(), expected["shank.phi"].to_numpy())
    np.testing.assert_array_equal(df["hydraulic_servo.F_L"].to_numpy(), expected["hydraulic_servo.F_L"].to_numpy())


@pytest.mark.parametrize("model", ["hydraulic_servo", "shank"])
def test_fmu_defaults_are_the_component_config(model: str) -> None:
    """The FMUs' start values (model.toml) and components/<model>.toml hold the same parameter set."""
    import tomllib

    with open(ref.ROOT / "fmus" / model / "model.toml", "rb") as f:
        starts = {v["name"]: v["start"] for v in tomllib.load(f)["variables"] if v.get("causality") == "parameter"}
    assert starts == ref.load_parameters(model)


def error_table() -> str:
    """Markdown table of the maximum errors against the monolithic reference, driven by the continuous command
    and by the command exactly as the co-simulation holds it (what the coupling alone costs); slow (a minute)."""
    reference = ref.solve_monolithic(ref.sine_command(AMPLITUDE, FREQUENCY), np.linspace(0.0, STOP, 10001))
    lines = ["| algorithm | step [ms] | max abs err F_L [N] | max abs err phi [rad] | coupling alone: F_L [N] | phi [rad] |",
             "|---|---|---|---|---|---|"]
    for a, valve_first in (("gauss-seidel", False), ("jacobi", False), ("gauss-seidel", True)):
        for h in STEPS:
            df = cosimulate(h, a, valve_first=valve_first)
            e = max_errors(df, reference)
            held = ref.solve_monolithic(held_command(h, 1 if a == "gauss-seidel" else 0),
                                        np.linspace(0.0, STOP, 10001))
            c = max_errors(df, held)
            name = a + (" (valve first)" if valve_first else "")
            lines.append(f"| {name} | {h * 1e3:g} | {e['hydraulic_servo.F_L']:.3g} | {e['shank.phi']:.3g} | "
                         f"{c['hydraulic_servo.F_L']:.3g} | {c['shank.phi']:.3g} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(error_table())
