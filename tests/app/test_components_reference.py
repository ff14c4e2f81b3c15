"""SineReference and GaitReference: values and exact derivatives against finite differences and Eq A4."""
import math

import numpy as np
import pytest

from components.reference import GAIT_COEFFICIENTS_DEG, GaitReference, SineReference, moment_arm


def _sine(**p):
    r = SineReference("ref")
    r.set(p)
    r.setup(0.0, 1.0)
    r.exit_initialization()
    return r


def _at(r, t):
    r._evaluate(t)
    return r.F_d, r.F_d_dot, r.F_d_ddot


def test_sine_values_and_derivatives_match_finite_differences():
    r = _sine(amplitude=200.0, frequency=10.0, phase=0.3, offset=5.0)
    d = 1e-6
    for t in np.linspace(0.0, 0.2, 17):
        f0, f1, f2 = _at(r, t)
        assert f0 == pytest.approx(5.0 + 200.0 * math.sin(2 * math.pi * 10.0 * t + 0.3), abs=1e-9)
        fp, fp1, _ = _at(r, t + d)
        fm, fm1, _ = _at(r, t - d)
        assert f1 == pytest.approx((fp - fm) / (2 * d), rel=1e-6, abs=1e-3)
        assert f2 == pytest.approx((fp1 - fm1) / (2 * d), rel=1e-6, abs=1e-1)


def test_sine_outputs_the_sample_at_the_start_of_the_step():
    r = _sine(amplitude=1.0, frequency=1.0)
    assert r.F_d == 0.0
    r.do_step(0.25, 1e-3)
    assert r.F_d == pytest.approx(1.0)


def _gait():
    g = GaitReference("gait")
    g.setup(0.0, 2.0)
    g.exit_initialization()
    return g


def test_gait_profile_is_the_documented_series():
    g = _gait()
    a0, *harm = GAIT_COEFFICIENTS_DEG
    for p in (0.0, 0.3, 0.62, 0.9):
        t = p * g.stride_period
        expect = a0 + sum(a * math.cos(2 * math.pi * k * p) + b * math.sin(2 * math.pi * k * p)
                          for k, (a, b) in enumerate(harm, start=1))
        assert math.degrees(g.angle(t)[0]) == pytest.approx(expect, abs=1e-9)
    degs = [math.degrees(g.angle(t)[0]) for t in np.linspace(0, g.stride_period, 500)]
    assert -21.0 < min(degs) < -19.0 and 10.0 < max(degs) < 12.0


def test_moment_arm_matches_printed_eq_a4_and_dl_dphi():
    g = _gait()
    l1, l2, th = g._l1, g._l2, g._theta
    for phi in np.linspace(-0.5, 0.5, 11):
        l, M, dM, ddM = moment_arm(phi, l1, l2, th)
        gamma = math.acos((l1 ** 2 - l2 ** 2 - l ** 2) / (-2 * l2 * l))      # Eq A4 as printed
        assert abs(M) == pytest.approx(l2 * math.sin(gamma), rel=1e-9)
        d = 1e-6
        lp = moment_arm(phi + d, l1, l2, th)
        lm = moment_arm(phi - d, l1, l2, th)
        assert M == pytest.approx((lp[0] - lm[0]) / (2 * d), rel=1e-6)
        assert dM == pytest.approx((lp[1] - lm[1]) / (2 * d), rel=1e-5, abs=1e-8)
        assert ddM == pytest.approx((lp[2] - lm[2]) / (2 * d), rel=1e-4, abs=1e-7)
    # the shank's geometry (components/shank.toml): vertical cylinder 0.055 m behind the axis at phi = 0
    l0, M0, _, _ = moment_arm(0.0, l1, l2, th)
    assert l0 == pytest.approx(0.28) and M0 == pytest.approx(0.055)


def test_gait_force_is_eq_a5_and_its_derivatives_are_exact():
    g = _gait()
    d = 1e-6
    for t in np.linspace(0.0, 1.1, 23):
        g._evaluate(t)
        F, F1, F2, phi, M = g.F_d, g.F_d_dot, g.F_d_ddot, g.phi, g.M
        assert F == pytest.approx(g.m * g.g * g.r * math.sin(phi) / M, rel=1e-12, abs=1e-12)
        g._evaluate(t + d)
        Fp, Fp1 = g.F_d, g.F_d_dot
        g._evaluate(t - d)
        Fm, Fm1 = g.F_d, g.F_d_dot
        assert F1 == pytest.approx((Fp - Fm) / (2 * d), rel=1e-5, abs=1e-2)
        assert F2 == pytest.approx((Fp1 - Fm1) / (2 * d), rel=1e-5, abs=1.0)
