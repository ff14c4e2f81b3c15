"""Delivered-force control (components/friction_compensation.py): Eq 12 values, derivatives, the velocity observer,
and the closed loop on the rig: the rod force follows F_d far better than with the paper's F_L control."""
import math

import numpy as np
import pytest

from components.friction_compensation import FrictionCompensation, friction_curve, tracking_gains
from cosim.master.simulation import run_scenario
from cosim.formats.load import load_scenario
from reference_plant import friction, hydraulic_defaults
from paths import ROOT

SCEN = ROOT / "scenarios"
HP = hydraulic_defaults()
NOMINAL = (HP["F_c"], HP["F_s"], HP["v_s"], HP["b"])


def test_friction_curve_without_smoothing_is_eq_12_of_the_plant():
    for v in (-0.05, -0.012, -0.003, -1e-4, 0.0, 2e-5, 0.004, 0.01, 0.03, 0.1):
        f, _, _ = friction_curve(v, *NOMINAL, v_eps=0.0)
        assert f == pytest.approx(float(friction(v, HP)), rel=1e-14, abs=1e-12)
    # a hand value: v = 1 cm/s = v_s: (4 + 2/e) + 100 N
    assert friction_curve(0.01, *NOMINAL, v_eps=0.0)[0] == pytest.approx(104.0 + 2.0 / math.e, rel=1e-14)
    assert friction_curve(0.0, *NOMINAL, v_eps=0.0)[0] == 0.0


def test_smoothed_friction_is_eq_12_with_tanh_and_its_derivatives_match_finite_differences():
    F_c, F_s, v_s, b = NOMINAL
    v_eps = 1e-3
    for v in np.linspace(-0.04, 0.04, 41):
        f, f1, f2 = friction_curve(v, F_c, F_s, v_s, b, v_eps)
        expected = (F_c + (F_s - F_c) * math.exp(-(v / v_s) ** 2)) * math.tanh(v / v_eps) + b * v
        assert f == pytest.approx(expected, rel=1e-13, abs=1e-12)
        d = 1e-7
        fp, fp1, _ = friction_curve(v + d, F_c, F_s, v_s, b, v_eps)
        fm, fm1, _ = friction_curve(v - d, F_c, F_s, v_s, b, v_eps)
        assert f1 == pytest.approx((fp - fm) / (2 * d), rel=1e-6)
        assert f2 == pytest.approx((fp1 - fm1) / (2 * d), rel=1e-5, abs=1e-3 * (b / v_eps))
    # far from zero the smoothing is invisible: Eq 12 itself
    assert friction_curve(0.02, F_c, F_s, v_s, b, v_eps)[0] == pytest.approx(
        float(friction(0.02, HP)), rel=1e-12)


@pytest.mark.parametrize("bandwidth", [50.0, 200.0, 1000.0])
def test_velocity_observer_has_a_triple_pole_at_exp_minus_bandwidth_h(bandwidth):
    h = 1e-3
    lv, la, lj = tracking_gains(bandwidth, h)
    Phi = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    A = (np.eye(3) - np.array([[lv], [la], [lj]]) @ np.array([[1.0, 0.0, 0.0]])) @ Phi
    theta = math.exp(-bandwidth * h)
    # the characteristic polynomial is (z - theta)^3 (a triple root: compare coefficients, not eigenvalues)
    assert np.poly(A) == pytest.approx(np.poly([theta] * 3), abs=1e-12)


def _component(**p):
    c = FrictionCompensation("friction")
    c.set(p)
    return c


def _drive(c, t_end, v, F_d, h=1e-3):
    """Step the component with exact inputs v(t) = (v, v', v''), F_d(t) = (F, F', F''); returns the last time."""
    t = 0.0
    c.xc_dot = v(t)[0]
    c.F_d, c.F_d_dot, c.F_d_ddot = F_d(t)
    c.exit_initialization()
    while t < t_end - 1e-12:
        t += h
        c.xc_dot = v(t)[0]
        c.F_d, c.F_d_dot, c.F_d_ddot = F_d(t)
        c.do_step(t, h)
    return t


def test_target_and_its_derivatives_follow_the_chain_rule_on_a_smooth_input():
    V, w = 0.02, 2 * math.pi * 1.0                     # 2 cm/s at 1 Hz: the velocity never dwells near zero for long
    v = lambda t: (V * math.sin(w * t + 0.7), V * w * math.cos(w * t + 0.7), -V * w * w * math.sin(w * t + 0.7))
    F_d = lambda t: (200 * math.sin(4 * math.pi * t), 800 * math.pi * math.cos(4 * math.pi * t),
                     -3200 * math.pi ** 2 * math.sin(4 * math.pi * t))
    p = dict(F_c_hat=4.0, F_s_hat=6.0, v_s_hat=0.01, b_hat=1e4, v_eps=1e-3)
    c = _component(bandwidth=1000.0, **p)
    errs = []
    for t_end in np.arange(0.5, 1.5, 0.0371):
        t = _drive(c, t_end, v, F_d)
        x, x1, x2 = v(t)
        if abs(x) < 3e-3:                                # the smoothed sgn's steep part: compare away from it
            continue
        f, f1, f2 = friction_curve(x, p["F_c_hat"], p["F_s_hat"], p["v_s_hat"], p["b_hat"], p["v_eps"])
        F, F1, F2 = F_d(t)
        errs.append((c.F_ref - (F + f), c.F_ref_dot - (F1 + f1 * x1), c.F_ref_ddot - (F2 + f2 * x1 * x1 + f1 * x2)))
        assert c.F_f_hat == pytest.approx(c.F_ref - F, abs=1e-9)
    e = np.abs(np.array(errs)).max(axis=0)
    # the observer's lag at 1 Hz with poles at exp(-1000 h): measured 1e-5 N, 0.11 N/s and 131 N/s^2. Bounds:
    # F_ref within 1e-3 N (of 400 N), F_ref' within 0.05 % of b V w = 1257 N/s, F_ref'' within 2.5 % of b V w^2
    assert len(errs) > 15
    assert e[0] < 1e-3 and e[1] < 5e-4 * 1e4 * V * w and e[2] < 0.025 * 1e4 * V * w * w


def test_disabled_passes_the_desired_force_through():
    c = _component(enabled=False)
    _drive(c, 0.05, lambda t: (0.02, 0.0, 0.0), lambda t: (100.0 + t, 1.0, 2.0))
    assert c.F_ref == pytest.approx(100.05, abs=1e-12)
    assert (c.F_ref_dot, c.F_ref_ddot, c.F_f_hat) == (1.0, 2.0, 0.0)


def _rod_error(name, enabled, stop=1.2, t0=0.6):
    sc = load_scenario(SCEN / name, overrides={"friction.enabled": enabled}, stop_time=stop)
    df = run_scenario(sc, csv=False)
    m = df["time"] >= t0
    e = (df["sensor.F_rod_sample"] - df["reference.F_d"])[m].to_numpy()
    return np.abs(e).max(), np.sqrt(np.mean(e * e))


@pytest.mark.parametrize("name", ["rig_smc_2hz.toml", "rig_rbf_2hz.toml"])
def test_rig_delivered_force_error_is_far_below_the_uncompensated_one(name):
    comp_max, comp_rms = _rod_error(name, True)
    raw_max, raw_rms = _rod_error(name, False)
    # measured (0.6 .. 1.2 s): about 20 / 5 N compensated, 145 / 100 N with the paper's F_L control
    assert raw_max > 100.0 and raw_rms > 60.0
    assert comp_max < 30.0 and comp_rms < 8.0               # the paper's rig band, about 30 N
    assert comp_rms < 0.1 * raw_rms
