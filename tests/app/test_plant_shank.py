"""shank FMU against analytic and scipy references (docs/model.md, Eqs 10-11 and A1-A4)."""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

import reference_plant as ref
from plant_fmus import Slave, build, run

SP = ref.shank_defaults()
OUTPUTS = ["phi", "phi_dot", "x_c", "xc_dot", "l", "M", "xc_ddot"]
OMEGA = math.sqrt(SP["m"] * SP["g"] * SP["r"] / SP["J"])


@pytest.fixture(scope="module")
def fmu() -> object:
    return build("shank", "2.0")


def _direct_length(phi: float) -> float:
    """|R(phi) d2 - d1| with the mounting points of Eq A1, rotated explicitly."""
    d1, d2 = ref.mounting_points(phi, SP)
    return float(np.linalg.norm(d2 - d1))


def _eq_a4(l: float) -> float:
    """|M| as printed in Eq A4: l_od2 sin(acos((l_od1^2 - l_od2^2 - l^2) / (-2 l_od2 l)))."""
    l1, l2 = math.hypot(SP["x1"], SP["x2"]), math.hypot(SP["x3"], SP["x4"])
    return l2 * math.sin(math.acos((l1 ** 2 - l2 ** 2 - l ** 2) / (-2 * l2 * l)))


def test_small_angle_pendulum(fmu) -> None:
    phi0, w0 = 0.01, 0.02
    r = run(fmu, OUTPUTS, stop=3.0, step=1e-3, inputs=lambda t: {"F_cyl": 0.0},
            parameters={"phi0": phi0, "phi_dot0": w0})
    t = r["time"]
    phi = phi0 * np.cos(OMEGA * t) + w0 / OMEGA * np.sin(OMEGA * t)
    amp = math.hypot(phi0, w0 / OMEGA)
    phi_dot = -phi0 * OMEGA * np.sin(OMEGA * t) + w0 * np.cos(OMEGA * t)
    # the nonlinear frequency is OMEGA (1 - amp^2/16): a phase lag of 1.2e-4 rad after 3 s
    np.testing.assert_allclose(r["phi"], phi, rtol=0, atol=3e-4 * amp)
    np.testing.assert_allclose(r["phi_dot"], phi_dot, rtol=0, atol=3e-4 * amp * OMEGA)
    assert OMEGA == pytest.approx(6.19, abs=0.005)


def test_large_swing_vs_scipy(fmu) -> None:
    """Full nonlinear pendulum (0.6 rad) against solve_ivp at tight tolerance."""
    phi0 = 0.6
    r = run(fmu, ["phi", "phi_dot"], stop=2.0, step=1e-3, inputs=lambda t: {"F_cyl": 0.0},
            parameters={"phi0": phi0})
    sol = solve_ivp(lambda t, y: [y[1], -OMEGA ** 2 * math.sin(y[0])], (0, 2.0), [phi0, 0.0],
                    t_eval=r["time"], rtol=1e-12, atol=1e-12, method="DOP853")
    np.testing.assert_allclose(r["phi"], sol.y[0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(r["phi_dot"], sol.y[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("phi", np.radians([-45.0, -20.0, -5.0, 0.0, 3.0, 20.0, 45.0, 90.0]))
def test_geometry_matches_rotated_mounting_points(fmu, phi: float) -> None:
    with Slave(fmu, {"phi0": phi, "phi_dot0": 0.7}) as s:
        l, x_c, M, xc_dot = s.get(["l", "x_c", "M", "xc_dot"])
    assert l == pytest.approx(_direct_length(phi), rel=1e-13)
    assert x_c == pytest.approx(l - SP["l_0"] - SP["x_c0"], abs=1e-15)
    eps = 1e-6
    dl = (_direct_length(phi + eps) - _direct_length(phi - eps)) / (2 * eps)
    assert M == pytest.approx(dl, rel=1e-8)                                   # M = dl/dphi (virtual work)
    assert abs(M) == pytest.approx(_eq_a4(l), rel=1e-10)                      # |M| is Eq A4
    assert xc_dot == pytest.approx(M * 0.7, rel=1e-14)


def test_geometry_design_point(fmu) -> None:
    """The chosen mounting: l(0) = l_0 = 0.28 m, M(0) = 0.055 m, inside the stroke over +-20 deg."""
    with Slave(fmu) as s:
        l, x_c, M = s.get(["l", "x_c", "M"])
    assert l == pytest.approx(0.28, abs=1e-12) and x_c == pytest.approx(0.0, abs=1e-12)
    assert M == pytest.approx(0.055, rel=1e-12)
    for deg in (-20.0, 20.0):
        length = _direct_length(math.radians(deg))
        assert 0.23 < length < 0.23 + 0.1016
        with Slave(fmu, {"phi0": math.radians(deg)}) as s:
            assert 0.045 < s.get(["M"])[0] < 0.06


def test_power_balance_and_driven_motion(fmu) -> None:
    """Constant cylinder force: J phi'' = M F - m g r sin(phi) against solve_ivp with the direct geometry."""
    F = 800.0

    def rhs(t: float, y: np.ndarray) -> list[float]:
        d1, d2 = ref.mounting_points(y[0], SP)
        d2_rate = np.array([-d2[1], d2[0]])                  # d(d2)/dphi for a counter-clockwise rotation
        M = float((d2 - d1) @ d2_rate) / float(np.linalg.norm(d2 - d1))
        return [y[1], (M * F - SP["m"] * SP["g"] * SP["r"] * math.sin(y[0])) / SP["J"]]

    r = run(fmu, OUTPUTS, stop=1.0, step=1e-3, inputs=lambda t: {"F_cyl": F})
    sol = solve_ivp(rhs, (0, 1.0), [SP["phi0"], SP["phi_dot0"]], t_eval=r["time"], rtol=1e-11, atol=1e-12,
                    method="DOP853")
    np.testing.assert_allclose(r["phi"], sol.y[0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(r["phi_dot"], sol.y[1], rtol=0, atol=1e-6)
    assert r["phi"].max() > 0.2          # extending the cylinder raises phi
    # piston acceleration: time derivative of xc_dot (central difference of the recorded signal)
    t = r["time"]
    np.testing.assert_allclose(r["xc_ddot"][1:-1], np.gradient(r["xc_dot"], t)[1:-1], rtol=0,
                               atol=1e-4 * abs(r["xc_ddot"]).max())
    # x_c is the integral of xc_dot
    np.testing.assert_allclose(np.diff(r["x_c"]), 0.5 * (r["xc_dot"][1:] + r["xc_dot"][:-1]) * np.diff(t),
                               rtol=0, atol=1e-8)


def test_xc_ddot_feeds_through_from_force(fmu) -> None:
    with Slave(fmu, {"phi0": 0.1, "phi_dot0": -0.3}) as s:
        s.set({"F_cyl": 0.0})
        (a0,) = s.get(["xc_ddot"])
        s.set({"F_cyl": 1000.0})
        (a1,) = s.get(["xc_ddot"])
        M, phi, phi_dot = s.get(["M", "phi", "phi_dot"])
    _, M_ref, dM = ref.geometry(0.1, SP)
    assert M == pytest.approx(float(M_ref), rel=1e-14)
    expected0 = dM * phi_dot ** 2 + M * (-SP["m"] * SP["g"] * SP["r"] * math.sin(phi)) / SP["J"]
    assert a0 == pytest.approx(float(expected0), rel=1e-12)
    assert a1 - a0 == pytest.approx(M * M * 1000.0 / SP["J"], rel=1e-12)


def test_fmpy_validation_clean() -> None:
    for version in ("2.0", "3.0"):
        assert validate_fmu(str(build("shank", version))) == []


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_simulate_fmu_standalone(fmi_type: str) -> None:
    res = fmpy.simulate_fmu(str(build("shank", "2.0")), fmi_type=fmi_type, stop_time=2.0, output_interval=1e-2,
                            start_values={"phi0": 0.01}, output=["phi"], relative_tolerance=1e-10)
    np.testing.assert_allclose(res["phi"], 0.01 * np.cos(OMEGA * res["time"]), rtol=0, atol=2e-5)


def test_fmi2_and_fmi3_identical() -> None:
    inputs = lambda t: {"F_cyl": 600.0 * math.sin(2 * math.pi * 2 * t)}
    r2 = run(build("shank", "2.0"), OUTPUTS, stop=0.5, step=1e-3, inputs=inputs)
    r3 = run(build("shank", "3.0"), OUTPUTS, stop=0.5, step=1e-3, inputs=inputs)
    for name in OUTPUTS:
        np.testing.assert_array_equal(r2[name], r3[name])
