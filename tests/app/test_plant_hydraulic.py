"""hydraulic_servo FMU against analytic solutions of its equations (docs/model.md, Eqs 1, 8-9, 12-15)."""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.linalg import expm

import reference_plant as ref
from plant_fmus import Slave, build, run

HP = ref.hydraulic_defaults()
OUTPUTS = ["F_L", "x_v", "p_L", "p_1", "p_2", "q_L", "F_f", "F_rod"]


@pytest.fixture(scope="module")
def fmu() -> object:
    return build("hydraulic_servo", "2.0")


def _zoh_exact(u: np.ndarray, v: np.ndarray, h: float, F0: float, x0: float) -> np.ndarray:
    """Exact states [F_L, x_v] at the communication points for inputs held over each step (matrix exponential)."""
    n1, n2, n3, n4 = ref.coefficients(HP)
    tau, k_s = HP["tau"], HP["k_s"]
    # augmented linear system z = [F_L, x_v, 1]: the held inputs enter the constant column
    y = np.empty((len(u), 2))
    y[0] = F0, x0
    for k in range(len(u) - 1):
        A = np.array([[-n3, n1, n4 - n2 * v[k]], [0.0, -1.0 / tau, k_s * u[k] / tau], [0.0, 0.0, 0.0]])
        y[k + 1] = (expm(A * h) @ np.array([*y[k], 1.0]))[:2]
    return y


def test_coefficients_as_documented(fmu) -> None:
    with Slave(fmu) as s:
        n = s.get(["n1", "n2", "n3", "n4"])
    beta, A1, A2, V0, p_s = HP["beta"], HP["A1"], HP["A2"], HP["V0"], HP["p_s"]
    leak2 = 2 * HP["K_c"] + 2 * HP["C_in"] + HP["C_ex"]
    expected = [beta * (A1 + A2) * HP["K_q"] / V0, beta * (A1 + A2) ** 2 / (2 * V0), beta * leak2 / V0,
                -beta * leak2 * (A2 - A1) * p_s / (2 * V0)]
    np.testing.assert_allclose(n, expected, rtol=1e-14)
    np.testing.assert_allclose(n, [4.9237e8, 7.2367e6, 2024.18, 6.9834e5], rtol=1e-4)   # docs/model.md
    assert n[3] / n[2] == pytest.approx((A1 - A2) * p_s / 2, rel=1e-12)                # null-command force


def test_coefficients_agree_with_the_controllers_model(fmu) -> None:
    """The observer/controllers compute n1..n4 from the same parameters (components/hydraulics.py, C_t)."""
    hydraulics = pytest.importorskip("components.hydraulics")
    with Slave(fmu) as s:
        n = s.get(["n1", "n2", "n3", "n4"])
    nominal = hydraulics.coefficients(HP["beta"], HP["A1"], HP["A2"], HP["V0"], HP["K_q"], HP["K_c"],
                                      HP["C_in"] + HP["C_ex"] / 2, HP["p_s"])
    np.testing.assert_allclose(n, nominal, rtol=1e-14)


def test_valve_first_order_response(fmu) -> None:
    u0 = 1e-3
    r = run(fmu, ["x_v"], stop=0.03, step=5e-4, inputs=lambda t: {"u": u0})
    expected = HP["k_s"] * u0 * (1 - np.exp(-r["time"] / HP["tau"]))
    np.testing.assert_allclose(r["x_v"], expected, rtol=0, atol=1e-9 * HP["k_s"] * u0)
    k_tau = int(np.argmin(abs(r["time"] - HP["tau"])))
    assert r["time"][k_tau] == pytest.approx(HP["tau"])
    assert r["x_v"][k_tau] / (HP["k_s"] * u0) == pytest.approx(1 - math.exp(-1), rel=1e-8)


@pytest.mark.parametrize("u0, F_L0, x_v0", [(0.5e-3, 0.0, 0.0), (-1e-3, 200.0, 0.4e-3)])
def test_blocked_piston_build_up(fmu, u0: float, F_L0: float, x_v0: float) -> None:
    hp = {**HP, "F_L0": F_L0, "x_v0": x_v0}
    r = run(fmu, OUTPUTS, stop=0.06, step=1e-3, inputs=lambda t: {"u": u0, "xc_dot": 0.0},
            parameters={"F_L0": F_L0, "x_v0": x_v0})
    F_L, x_v = ref.blocked_piston(r["time"], u0, hp)
    scale = abs(F_L).max()
    np.testing.assert_allclose(r["F_L"], F_L, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(r["x_v"], x_v, rtol=0, atol=1e-12)
    A1, A2, p_s = HP["A1"], HP["A2"], HP["p_s"]
    p_L = (2 * F_L + (A2 - A1) * p_s) / (A1 + A2)
    np.testing.assert_allclose(r["p_L"], p_L, rtol=0, atol=1e-6 * scale / A1)
    np.testing.assert_allclose(r["p_1"], (p_s + p_L) / 2, rtol=0, atol=1e-6 * scale / A1)
    np.testing.assert_allclose(r["p_2"], (p_s - p_L) / 2, rtol=0, atol=1e-6 * scale / A1)
    np.testing.assert_allclose(A1 * r["p_1"] - A2 * r["p_2"], r["F_L"], rtol=1e-12, atol=1e-9)   # Eq 8
    np.testing.assert_allclose(r["q_L"], HP["K_q"] * r["x_v"] - HP["K_c"] * r["p_L"], rtol=1e-12, atol=1e-20)  # Eq 1
    # steady state: 375 N per mA of command on top of the 345 N null-command force (docs/model.md)
    n1, _, n3, n4 = ref.coefficients(HP)
    assert r["F_L"][-1] == pytest.approx((n1 * HP["k_s"] * u0 + n4) / n3, rel=1e-3)


def test_piston_velocity_term(fmu) -> None:
    """Constant xc_dot, no command: F_L relaxes to (n4 - n2 v)/n3 with rate n3 (sign of n2 in Eq 15)."""
    v = 0.01
    r = run(fmu, ["F_L"], stop=0.005, step=1e-4, inputs=lambda t: {"u": 0.0, "xc_dot": v})
    _, n2, n3, n4 = ref.coefficients(HP)
    F_ss = (n4 - n2 * v) / n3
    expected = F_ss + (HP["F_L0"] - F_ss) * np.exp(-n3 * r["time"])
    np.testing.assert_allclose(r["F_L"], expected, rtol=0, atol=1e-6 * abs(F_ss))


def _eq12(v: float) -> float:
    sgn = (v > 0) - (v < 0)
    return (HP["F_c"] + (HP["F_s"] - HP["F_c"]) * math.exp(-(v / HP["v_s"]) ** 2)) * sgn + HP["b"] * v


def test_friction_curve_is_eq12(fmu) -> None:
    velocities = [-0.05, -0.01, -0.003, -1e-4, -1e-9, 0.0, 1e-9, 1e-4, 0.003, 0.01, 0.05]
    with Slave(fmu, {"F_L0": 123.0}) as s:
        for v in velocities:
            s.set({"xc_dot": v})
            F_f, F_rod, F_L = s.get(["F_f", "F_rod", "F_L"])
            assert F_f == pytest.approx(_eq12(v), rel=1e-14, abs=1e-14)
            assert F_rod == pytest.approx(F_L - F_f, rel=1e-14, abs=1e-12)
            assert F_L == 123.0
    # Stribeck term even in v: F_f is odd, starts at F_s, tends to F_c + b v
    assert _eq12(1e-12) == pytest.approx(HP["F_s"], rel=1e-6)
    assert _eq12(0.05) - HP["b"] * 0.05 == pytest.approx(HP["F_c"], rel=1e-9)


def test_friction_is_odd_in_velocity(fmu) -> None:
    with Slave(fmu) as s:
        for v in np.linspace(1e-4, 0.03, 7):
            s.set({"xc_dot": v})
            (pos,) = s.get(["F_f"])
            s.set({"xc_dot": -v})
            (neg,) = s.get(["F_f"])
            assert pos == -neg and pos > 0


def test_substeps_make_1ms_steps_accurate(fmu) -> None:
    """The stiff pair (n3 = 2024 1/s, 1/tau = 286 1/s) at a 1 ms communication step vs the exact ZOH solution."""
    h, stop = 1e-3, 0.5
    t = np.arange(int(round(stop / h)) + 1) * h
    u = 2e-3 * np.sin(2 * np.pi * 2 * t)
    v = 0.02 * np.cos(2 * np.pi * 3 * t)
    exact = _zoh_exact(u, v, h, HP["F_L0"], HP["x_v0"])
    inputs = lambda tk: {"u": 2e-3 * math.sin(2 * math.pi * 2 * tk), "xc_dot": 0.02 * math.cos(2 * math.pi * 3 * tk)}
    scale = abs(exact[:, 0]).max()
    fine = run(fmu, ["F_L", "x_v"], stop=stop, step=h, inputs=inputs)
    err_fine = abs(fine["F_L"] - exact[:, 0]).max()
    assert err_fine < 1e-6 * scale
    np.testing.assert_allclose(fine["x_v"], exact[:, 1], rtol=0, atol=1e-8 * abs(exact[:, 1]).max())
    # one RK4 step per 1 ms (n3 h = 2.02) is stable but visibly wrong: why max_substep is 50 us
    coarse = run(fmu, ["F_L"], stop=stop, step=h, inputs=inputs, parameters={"n_substeps": 1, "max_substep": 0.0})
    err_coarse = abs(coarse["F_L"] - exact[:, 0]).max()
    assert err_coarse > 1e3 * err_fine
    assert np.all(np.isfinite(coarse["F_L"]))


def test_fmpy_validation_clean() -> None:
    for version in ("2.0", "3.0"):
        assert validate_fmu(str(build("hydraulic_servo", version))) == []


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_simulate_fmu_standalone(fmi_type: str) -> None:
    path = build("hydraulic_servo", "2.0")
    res = fmpy.simulate_fmu(str(path), fmi_type=fmi_type, stop_time=0.05, output_interval=1e-3,
                            start_values={"u": 1e-3}, output=["F_L", "x_v"], relative_tolerance=1e-10)
    F_L, x_v = ref.blocked_piston(res["time"], 1e-3, HP)
    np.testing.assert_allclose(res["x_v"], x_v, rtol=0, atol=1e-6 * abs(x_v).max())
    np.testing.assert_allclose(res["F_L"], F_L, rtol=0, atol=1e-4 * abs(F_L).max())


def test_fmi2_and_fmi3_identical() -> None:
    inputs = lambda t: {"u": 1e-3 * math.sin(2 * math.pi * 5 * t), "xc_dot": 0.01 * math.sin(2 * math.pi * 3 * t)}
    r2 = run(build("hydraulic_servo", "2.0"), OUTPUTS, stop=0.2, step=1e-3, inputs=inputs)
    r3 = run(build("hydraulic_servo", "3.0"), OUTPUTS, stop=0.2, step=1e-3, inputs=inputs)
    for name in OUTPUTS:
        np.testing.assert_array_equal(r2[name], r3[name])
