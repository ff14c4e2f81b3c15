"""servo_cylinder FMU (the physical plant, docs/model.md "Physical plant") against an independent scipy solve of
the same ODE, and its linearisation against the reduced model's Eq 15 coefficients (fmus/hydraulic_servo)."""
from __future__ import annotations

import ctypes
import math

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model
from fmpy.validation import validate_fmu

import reference_plant as ref
import reference_servo_cylinder as rs
from plant_fmus import Slave, build, run

HP = rs.defaults()
STATES = ["p_1", "p_2", "x_v", "x_c"]


@pytest.fixture(scope="module")
def fmu() -> object:
    return build("servo_cylinder", "2.0")


class RightHandSide:
    """The FMU's own right-hand side through its FMI 2.0 model-exchange interface: derivatives(states, inputs)."""

    def __init__(self, path, tmp, parameters) -> None:
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.order = [d.variable.derivative.name for d in md.derivatives]
        self.fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp)),
                             modelIdentifier=md.modelExchange.modelIdentifier, instanceName="rhs")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.setReal([self.vr[k] for k in parameters], list(parameters.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.enterContinuousTimeMode()

    def __call__(self, state: dict[str, float], u: float, xc_dot: float) -> dict[str, float]:
        self.fmu.setReal([self.vr["u"], self.vr["xc_dot"]], [u, xc_dot])
        n = len(self.order)
        self.fmu.setContinuousStates((ctypes.c_double * n)(*[state[k] for k in self.order]), n)
        dx = (ctypes.c_double * n)()
        self.fmu.getDerivatives(dx, n)
        return dict(zip(self.order, dx))

    def outputs(self, names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture()
def me(fmu, tmp_path):
    rhs = RightHandSide(fmu, tmp_path, HP)
    yield rhs
    rhs.close()


def reduced_force_rate(me, p_L: float, x_v: float, xc_dot: float) -> float:
    """d/dt of the reduced model's load force (A1 + A2)/2 p_L + (A1 - A2)/2 p_s along the physical model, at
    p_1 + p_2 = p_s (Eq 9), mid-stroke."""
    p_s = HP["p_s"]
    d = me({"p_1": (p_s + p_L) / 2, "p_2": (p_s - p_L) / 2, "x_v": x_v, "x_c": 0.0}, 0.0, xc_dot)
    return (HP["A1"] + HP["A2"]) / 2 * (d["p_1"] - d["p_2"])


def test_linearisation_is_the_reduced_models_eq15(me) -> None:
    """n1..n4 from central differences of the FMU's right-hand side at p_1 = p_2 = p_s/2, x_v = 0, at rest, equal
    the coefficients of the reduced FMU (hydraulic_servo) with the same parameters."""
    area = (HP["A1"] + HP["A2"]) / 2
    dx, dv, dp = 1e-7, 1e-6, 10.0
    n1 = (reduced_force_rate(me, 0.0, dx, 0.0) - reduced_force_rate(me, 0.0, -dx, 0.0)) / (2 * dx)
    n2 = -(reduced_force_rate(me, 0.0, 0.0, dv) - reduced_force_rate(me, 0.0, 0.0, -dv)) / (2 * dv)
    n3 = -(reduced_force_rate(me, dp, 0.0, 0.0) - reduced_force_rate(me, -dp, 0.0, 0.0)) / (2 * dp * area)
    F_op = (HP["A1"] - HP["A2"]) / 2 * HP["p_s"]            # the reduced F_L at p_L = 0
    n4 = reduced_force_rate(me, 0.0, 0.0, 0.0) + n3 * F_op
    reduced = {k: v for k, v in HP.items() if k in ref.hydraulic_defaults()}
    with Slave(build("hydraulic_servo"), reduced) as s:
        expected = s.get(["n1", "n2", "n3", "n4"])
    np.testing.assert_allclose([n1, n2, n3], expected[:3], rtol=1e-6)
    assert n4 == pytest.approx(expected[3], rel=1e-6)
    assert me.outputs(["n1", "n2", "n3", "n4"]) == pytest.approx(expected, rel=1e-14)


def test_linearisation_holds_for_other_parameters(fmu, tmp_path) -> None:
    """The same agreement with the realistic valve (small K_c) and a lower supply: K_v follows K_q and p_s."""
    hp = dict(HP, K_c=1.5e-12, p_s=10e6, p_relief=10e6)
    rhs = RightHandSide(fmu, tmp_path, hp)
    try:
        p = hp["p_s"] / 2
        d = lambda dx: rhs({"p_1": p, "p_2": p, "x_v": dx, "x_c": 0.0}, 0.0, 0.0)
        q_gain = (d(1e-7)["p_1"] - d(-1e-7)["p_1"]) / 2e-7 * hp["V0"] / hp["beta"]
        assert q_gain == pytest.approx(hp["K_q"], rel=1e-6)
        assert rhs.outputs(["K_v"])[0] == pytest.approx(hp["K_q"] / math.sqrt(p), rel=1e-14)
    finally:
        rhs.close()


def test_orifice_law_and_laminar_region(me) -> None:
    """Q_1 with the edge P-A open: K_v x_v sqrt(p_s - p_1) outside the laminar region, continuous at its border,
    and the null leakage K_c (p_s - 2 p_1) at x_v = 0."""
    p_s, K_v, K_c, p_tr, x_v = HP["p_s"], HP["K_q"] / math.sqrt(HP["p_s"] / 2), HP["K_c"], HP["p_tr"], 5e-3

    def q1(p1: float, xv: float = x_v) -> float:
        me({"p_1": p1, "p_2": 1e6, "x_v": xv, "x_c": 0.0}, 0.0, 0.0)
        return me.outputs(["Q_1"])[0]

    assert q1(2e6) == pytest.approx(K_v * x_v * math.sqrt(4e6) + K_c * (p_s - 4e6), rel=1e-13)
    assert q1(2e6, -x_v) == pytest.approx(-K_v * x_v * math.sqrt(2e6) + K_c * (p_s - 4e6), rel=1e-13)
    assert q1(2e6, 0.0) == pytest.approx(K_c * (p_s - 4e6), rel=1e-13)
    edge = p_s - p_tr
    assert q1(edge + 1e-3) == pytest.approx(q1(edge - 1e-3), rel=1e-8)                 # value continuous
    slope_in = (q1(edge + 1.0) - q1(edge)) / 1.0
    slope_out = (q1(edge) - q1(edge - 1.0)) / 1.0
    assert slope_in == pytest.approx(slope_out, rel=1e-4)                              # and its slope
    assert q1(p_s) == pytest.approx(K_c * (p_s - 2 * p_s), rel=1e-13)                  # no drop, no orifice flow
    assert q1(p_s + 1e4) < q1(p_s)                                                     # reversed flow, sign kept


@pytest.mark.parametrize("case", ["inside", "limits"])
def test_against_scipy_solve(fmu, case: str) -> None:
    """1 ms communication steps (inputs held) against Radau at rtol 1e-10 on the same held inputs; "limits"
    cavitates chamber 1 (piston pulled out fast, valve closed) and then drives chamber 1 into the relief."""
    if case == "inside":
        u = lambda t: 3e-3 * math.sin(2 * math.pi * 2 * t)
        v = lambda t: 0.02 * math.cos(2 * math.pi * 3 * t)
    else:
        u = lambda t: 0.0 if t < 0.1 else 8e-3
        v = lambda t: 0.6 if t < 0.1 else -0.3
    stop = 0.2
    t, y = rs.solve_held(u, v, 1e-3, stop, HP)
    r = run(fmu, [*STATES, "F_L", "valid"], stop, 1e-3, inputs=lambda t: {"u": u(t), "xc_dot": v(t)},
            parameters=HP)
    for i, name in enumerate(STATES):
        scale = max(np.abs(y[:, i]).max(), 1e-12)
        np.testing.assert_allclose(r[name], y[:, i], rtol=0, atol=1e-6 * scale, err_msg=name)
    np.testing.assert_allclose(r["F_L"], HP["A1"] * y[:, 0] - HP["A2"] * y[:, 1], rtol=0, atol=1e-3)
    lo, hi = HP["p_v"], HP["p_relief"]
    assert r["p_1"].min() >= lo and r["p_2"].min() >= lo and max(r["p_1"].max(), r["p_2"].max()) <= hi
    inside = ((r["p_1"] > lo + HP["p_band"]) & (r["p_1"] < hi - HP["p_band"])
              & (r["p_2"] > lo + HP["p_band"]) & (r["p_2"] < hi - HP["p_band"]))
    np.testing.assert_array_equal(r["valid"], inside.astype(float))
    if case == "inside":
        assert r["valid"].min() == 1.0
    else:
        assert r["p_1"][:100].min() < 100.0 and r["p_1"][100:].max() > 5.9e6
        assert r["valid"][1:100].max() == 0.0 and r["valid"][110:].max() == 0.0   # valid only while crossing


def test_fmpy_validation_clean() -> None:
    for version in ("2.0", "3.0"):
        assert validate_fmu(str(build("servo_cylinder", version))) == []


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_simulate_fmu_standalone(fmi_type: str) -> None:
    """fmpy alone (its own CVode in model exchange): the blocked piston under a 2 mA step against scipy."""
    path = build("servo_cylinder", "2.0")
    res = fmpy.simulate_fmu(str(path), fmi_type=fmi_type, stop_time=0.05, output_interval=1e-3,
                            start_values={"u": 2e-3}, output=["p_1", "p_2"], relative_tolerance=1e-10)
    sol = rs.solve_held(lambda t: 2e-3, lambda t: 0.0, 0.05, 0.05, HP)      # one held step, dense below
    from scipy.integrate import solve_ivp
    ref_sol = solve_ivp(lambda _t, x: rs.rhs(x, 2e-3, 0.0, HP), (0.0, 0.05), sol[1][0], method="Radau",
                        rtol=1e-11, atol=1e-3, t_eval=res["time"])
    for i, name in enumerate(["p_1", "p_2"]):
        np.testing.assert_allclose(res[name], ref_sol.y[i], rtol=0, atol=1e-5 * HP["p_s"], err_msg=name)


def test_fmi2_and_fmi3_identical() -> None:
    inputs = lambda t: {"u": 1e-3 * math.sin(2 * math.pi * 5 * t), "xc_dot": 0.01 * math.sin(2 * math.pi * 3 * t)}
    names = [*STATES, "F_L", "F_rod", "q_L", "valid"]
    r2 = run(build("servo_cylinder", "2.0"), names, stop=0.1, step=1e-3, inputs=inputs)
    r3 = run(build("servo_cylinder", "3.0"), names, stop=0.1, step=1e-3, inputs=inputs)
    for name in names:
        np.testing.assert_array_equal(r2[name], r3[name])


def test_bad_parameters_are_named() -> None:
    """An impossible pressure range fails at initialisation with the FMU's message naming the parameters."""
    from cosim.core.errors import CosimError
    from cosim.formats.load import load_scenario
    from cosim.master.simulation import run_scenario
    from paths import ROOT

    scenario = load_scenario(ROOT / "scenarios" / "paper_smc_2hz_physical.toml", overrides={"plant.p_relief": 1e5},
                             stop_time=0.01)
    with pytest.raises(CosimError, match=r"p_relief = 100000 Pa must exceed p_v = 0 Pa by more than 2 p_band"):
        run_scenario(scenario, csv=False)
