"""The gait case on the physical plant (issue 29): the wearer's imposed motion, the assist reference, the
pressure-feedback SMC, and scenarios/gait_assist_physical.toml delivering the assist force with the realistic
parameters (docs/model.md, "Gait assist on the physical plant")."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import reference_plant as ref
import reference_servo_cylinder as rs
from components.pressure_smc import PressureFeedbackSMC
from components.reference import AnkleAssistReference, GaitReference
from components.wearer import ImposedAnkleMotion
from cosim.formats.load import load_scenario
from cosim.master.simulation import run_scenario
from paths import ROOT

SCENARIO = ROOT / "scenarios" / "gait_assist_physical.toml"
STRIDE = 1.1


def _started(cls, **parameters):
    c = cls("c")
    for k, v in parameters.items():
        setattr(c, k, v)
    c.setup(0.0)
    c.exit_initialization()
    return c


def test_assist_reference_is_the_moment_over_the_arm_with_exact_derivatives() -> None:
    r = _started(AnkleAssistReference, assist=0.25, body_mass=75.0)
    t = np.linspace(0.0, STRIDE, 1101)
    rows = []
    for ti in t:
        r._evaluate(ti)
        rows.append((r.F_d, r.F_d_dot, r.F_d_ddot, r.tau_d, r.M, r.phi))
    F, dF, ddF, tau, M, phi = np.array(rows).T
    np.testing.assert_allclose(F, tau / M, rtol=1e-14)
    assert -tau.min() / (0.25 * 75.0) == pytest.approx(1.52, abs=0.01)          # the fitted peak, N m/kg
    assert t[np.argmin(tau)] / STRIDE == pytest.approx(0.50, abs=0.01)           # near 50 % of the cycle
    swing = (t / STRIDE > 0.68)
    assert np.abs(tau[swing]).max() < 0.06 * 0.25 * 75.0                         # ~0 in swing
    h = t[1] - t[0]
    np.testing.assert_allclose(dF[1:-1], (F[2:] - F[:-2]) / (2 * h), atol=1e-4 * np.abs(dF).max())
    np.testing.assert_allclose(ddF[1:-1], (dF[2:] - dF[:-2]) / (2 * h), atol=1e-3 * np.abs(ddF).max())
    g = _started(GaitReference)                                                  # the same angle profile
    for ti in (0.1, 0.55, 0.9):
        r._evaluate(ti)
        assert r.phi == g.angle(ti)[0]


def test_imposed_motion_follows_the_mounting_geometry() -> None:
    sp = ref.shank_defaults()
    w = _started(ImposedAnkleMotion)
    h = 1e-3
    for t in (0.0, 0.3, 0.68):
        w.do_step(t, h)
        l, M, _ = ref.geometry(w.phi, sp)
        assert w.x_c == pytest.approx(l - sp["l_0"] - sp["x_c0"], abs=1e-15)
        assert w.M == pytest.approx(M, rel=1e-12)
        assert w.xc_dot == pytest.approx(M * w.phi_dot, rel=1e-12)
        x_now = w.x_c
        step = w.xc_dot_step
        w.do_step(t + h, h)
        assert step * h == pytest.approx(w.x_c - x_now, rel=1e-12, abs=1e-18)  # the held input moves exactly
    w = _started(ImposedAnkleMotion)
    t = np.arange(0.0, STRIDE, 1e-4)
    v, a = [], []
    for ti in t:
        w._evaluate(ti)
        v.append(w.xc_dot)
        a.append(w.xc_ddot)
    np.testing.assert_allclose(np.gradient(v, t)[2:-2], np.array(a)[2:-2], atol=1e-3 * np.abs(a).max())
    noisy = _started(ImposedAnkleMotion, accel_noise_std=0.5, seed=3)
    noisy.do_step(0.2, h)
    assert noisy.xc_ddot_meas != noisy.xc_ddot and abs(noisy.xc_ddot_meas - noisy.xc_ddot) < 5.0


def test_controller_model_is_the_physical_plant() -> None:
    """The controller's F rate and flow gain b are the plant's Eqs 3-8 (tests/reference_servo_cylinder.py)."""
    hp = rs.defaults()
    c = _started(PressureFeedbackSMC, **{k: hp[k] for k in ("beta", "A1", "A2", "V0", "K_q", "K_c", "C_in",
                                                         "C_ex", "p_s", "p_tr", "k_s", "tau")})
    for p1, p2, x_v, v, x_c in [(2.1e6, 3.9e6, 2e-3, 0.05, 0.01), (4.0e6, 1.0e6, -3e-3, -0.2, -0.02),
                                (5.95e6, 0.05e6, 1e-3, 0.0, 0.0)]:
        d = rs.rhs(np.array([p1, p2, x_v, x_c]), 0.0, v, hp, limited=False)
        f, b, dp1, dp2 = c.rates(p1, p2, x_v, v, x_c)
        assert f == pytest.approx(hp["A1"] * d[0] - hp["A2"] * d[1], rel=1e-12)
        assert (dp1, dp2) == pytest.approx((d[0], d[1]), rel=1e-12)
        dx = 1e-9 * math.copysign(1.0, x_v)
        f2 = c.rates(p1, p2, x_v + dx, v, x_c)[0]
        assert b == pytest.approx((f2 - f) / dx, rel=1e-6)


def _run(**overrides):
    return run_scenario(load_scenario(SCENARIO, overrides=overrides), csv=False)


def _delivered_error(df):
    m = (df["time"] >= STRIDE).to_numpy()                     # from the second stride on
    return (df["sensor.F_rod_sample"] - df["reference.F_d"]).to_numpy()[m]


@pytest.fixture(scope="module")
def nominal():
    return _run()


def test_gait_assist_delivers_within_15N_rms_inside_the_pressure_limits(nominal) -> None:
    df = nominal
    e = _delivered_error(df)
    rms = float(np.sqrt(np.mean(e ** 2)))
    assert rms < 15.0                                        # issue 29: done when within 15 N RMS (measured 6.5)
    assert np.abs(e).max() < 100.0                           # spikes at the velocity reversals (measured 67)
    assert df["reference.F_d"].min() < -500.0                # a real assist: 25 % of the ankle moment
    assert df["plant.valid"].min() == 1.0
    assert df["plant.p_1"].min() > 0.5e6 and df["plant.p_2"].max() < 5.5e6
    assert np.abs(df["wearer.xc_dot"]).max() > 0.2           # the wearer moves the piston at gait speeds


@pytest.mark.parametrize("K_q", [14.56e-3, 21.84e-3])
def test_gait_assist_with_a_20_percent_flow_gain_error(K_q: float) -> None:
    """The plant's valve 20 % off the controller's K_q: the flow-gain estimate theta finds the ratio."""
    df = _run(**{"plant.K_q": K_q})
    e = _delivered_error(df)
    assert np.sqrt(np.mean(e ** 2)) < 15.0
    assert df["controller.theta"].iloc[-1] == pytest.approx(K_q / 18.2e-3, rel=0.05)
    without = _run(**{"plant.K_q": K_q, "controller.flow_gain_rate": 0.0})
    assert np.sqrt(np.mean(_delivered_error(without) ** 2)) > 3 * np.sqrt(np.mean(e ** 2))


def test_scenario_uses_the_realistic_sets() -> None:
    d = tomllib.loads(SCENARIO.read_text())
    assert d["components"]["plant"]["config"] == "../components/servo_cylinder_realistic.toml"
    realistic = ref.load_parameters("servo_cylinder_realistic")
    ctrl = tomllib.loads((ROOT / "components" / "pressure_smc.toml").read_text())["parameters"]
    assert {k: ctrl[k] for k in ("K_c", "K_q", "beta", "V0", "p_s", "p_tr")} == {
        k: realistic[k] for k in ("K_c", "K_q", "beta", "V0", "p_s", "p_tr")}
    fr = d["components"]["friction"]["parameters"]
    assert (fr["F_c_hat"], fr["F_s_hat"], fr["b_hat"]) == (realistic["F_c"], realistic["F_s"], realistic["b"])


def test_swing_load_is_the_foot_pendulum() -> None:
    """components/shank_ankle_swing.toml on the shank FMU: a small free swing at sqrt(m g r / J)."""
    from plant_fmus import build, run

    sp = ref.load_parameters("shank_ankle_swing")
    assert sp["J"] == pytest.approx(sp["m"] * (sp["r"] ** 2 + (0.475 * 0.26) ** 2), rel=0.01)
    out = run(build("shank"), ["phi"], stop=1.0, step=1e-3, parameters=dict(sp, phi0=0.01))
    w = math.sqrt(sp["m"] * sp["g"] * sp["r"] / sp["J"])
    np.testing.assert_allclose(out["phi"], 0.01 * np.cos(w * out["time"]), atol=2e-6)
