"""Delivered-force control: friction compensation of the desired force (Eq 12 and Eq A6, corrected).

The force loop (observer Eqs 16-18, SMC Eqs 19-25, RBF-SMC Eqs 26-32) controls the hydraulic load force F_L. The
force the cylinder delivers to the limb, what the rod load cell measures, is F_rod = F_L - F_f (Eq A6 with the
friction sign corrected, docs/model.md). To make F_rod follow the desired force F_d, the loop is given the target

    F_ref = F_d + F_f_hat(v_hat)          so that   F_rod = F_L - F_f ~ F_ref - F_f_hat = F_d

with F_f_hat the assumed friction of Eq 12 (even Stribeck exponent), its sign function smoothed:

    F_f_hat(v) = G(v) S(v) + b_hat v,     G(v) = F_c_hat + (F_s_hat - F_c_hat) exp(-(v / v_s_hat)^2)
    S(v)       = tanh(v / v_eps)          (v_eps = 0: S = sgn(v), Eq 12 exactly, sgn(0) = 0)

The controllers need F_ref' and F_ref'' (the F_d' and F_d'' of Eqs 21-25). They are computed by the chain rule,
from the analytic derivatives of F_d (inputs) and of the smooth friction curve, with the piston acceleration and
jerk from a kinematic observer of the measured velocity (never a finite difference of a noisy signal):

    F_ref'  = F_d'  + F_f_hat'(v) a
    F_ref'' = F_d'' + F_f_hat''(v) a^2 + F_f_hat'(v) j
    F_f_hat'  = G' S + G S' + b_hat,        F_f_hat'' = G'' S + 2 G' S' + G S''
    G' = -2 v / v_s^2 (G - F_c),     G'' = (4 v^2 / v_s^4 - 2 / v_s^2) (G - F_c)
    S' = (1 - S^2) / v_eps,          S'' = -2 S S' / v_eps

Kinematic observer (a constant-jerk model, x = [v, a, j]; the critically damped alpha-beta-gamma tracking filter,
three discrete poles at theta = exp(-bandwidth h)), once per sample: prediction over h, then correction with the
residual r = xc_dot_meas - v_pred:

    v <- v + h a + h^2/2 j + g r,     a <- a + h j + (q / h) r,     j <- j + (2 k / h^2) r
    g = 1 - theta^3,   q = 1.5 (1 - theta)^2 (1 + theta),   k = 0.5 (1 - theta)^3

With `enabled` = false the component passes F_d and its derivatives through (the loop then controls F_L, as in the
paper). Step: plain floats, a handful of operations, one exp and one tanh.
"""
from __future__ import annotations

import math

from cosim.core.python_component import PythonComponent


def friction_curve(v: float, F_c: float, F_s: float, v_s: float, b: float,
                   v_eps: float) -> tuple[float, float, float]:
    """(F_f, dF_f/dv, d2F_f/dv2) of Eq 12 (even Stribeck exponent) with sgn smoothed to tanh(v / v_eps).

    v_eps = 0 gives Eq 12 exactly, with the derivatives of sgn taken as zero (they exist only for v != 0).
    """
    q = v / v_s
    dG = (F_s - F_c) * math.exp(-q * q)
    G = F_c + dG
    G1 = -2.0 * q / v_s * dG
    G2 = (4.0 * q * q - 2.0) / (v_s * v_s) * dG
    if v_eps > 0.0:
        S = math.tanh(v / v_eps)
        S1 = (1.0 - S * S) / v_eps
        S2 = -2.0 * S * S1 / v_eps
    else:
        S = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        S1 = S2 = 0.0
    return G * S + b * v, G1 * S + G * S1 + b, G2 * S + 2.0 * G1 * S1 + G * S2


def tracking_gains(bandwidth: float, h: float) -> tuple[float, float, float]:
    """Correction gains (on v, a, j) of the critically damped alpha-beta-gamma filter: poles at exp(-bandwidth h)."""
    th = math.exp(-bandwidth * h)
    return 1.0 - th ** 3, 1.5 * (1.0 - th) ** 2 * (1.0 + th) / h, (1.0 - th) ** 3 / (h * h)


class FrictionCompensation(PythonComponent):
    """Desired force plus the assumed friction at the estimated piston velocity, with exact-chain-rule derivatives."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("F_d", "input", 0.0, unit="N", description="desired delivered (rod) force")
        d("F_d_dot", "input", 0.0, unit="N/s", description="first derivative of F_d")
        d("F_d_ddot", "input", 0.0, unit="N/s2", description="second derivative of F_d")
        d("xc_dot", "input", 0.0, unit="m/s", description="measured piston velocity")
        d("enabled", "parameter", True, description="false: pass F_d through (control F_L, as the paper)")
        d("F_c_hat", "parameter", 4.0, unit="N", description="assumed Coulomb friction (Eq 12)")
        d("F_s_hat", "parameter", 6.0, unit="N", description="assumed stiction force (Eq 12)")
        d("v_s_hat", "parameter", 0.01, unit="m/s", description="assumed Stribeck velocity (Eq 12)", min=1e-12)
        d("b_hat", "parameter", 1.0e4, unit="N.s/m", description="assumed viscous friction (Eq 12)")
        d("v_eps", "parameter", 1.0e-3, unit="m/s", description="sgn(v) smoothed to tanh(v/v_eps); 0: sgn", min=0.0)
        d("bandwidth", "parameter", 200.0, unit="1/s", description="pole of the velocity/acceleration observer",
          min=1e-12)
        d("F_ref", "output", 0.0, unit="N", description="load-force target F_d + F_f_hat")
        d("F_ref_dot", "output", 0.0, unit="N/s", description="first derivative of F_ref")
        d("F_ref_ddot", "output", 0.0, unit="N/s2", description="second derivative of F_ref")
        d("F_f_hat", "output", 0.0, unit="N", description="assumed friction at v_hat")
        d("v_hat", "output", 0.0, unit="m/s", description="estimated piston velocity")
        d("a_hat", "output", 0.0, unit="m/s2", description="estimated piston acceleration")
        d("j_hat", "output", 0.0, unit="m/s3", description="estimated piston jerk")

    def exit_initialization(self) -> None:
        self._h = None
        self.v_hat = self.xc_dot
        self.a_hat = self.j_hat = 0.0
        self._output()

    def _output(self) -> None:
        if not self.enabled:
            self.F_f_hat = 0.0
            self.F_ref, self.F_ref_dot, self.F_ref_ddot = self.F_d, self.F_d_dot, self.F_d_ddot
            return
        f, f1, f2 = friction_curve(self.v_hat, self.F_c_hat, self.F_s_hat, self.v_s_hat, self.b_hat, self.v_eps)
        a = self.a_hat
        self.F_f_hat = f
        self.F_ref = self.F_d + f
        self.F_ref_dot = self.F_d_dot + f1 * a
        self.F_ref_ddot = self.F_d_ddot + f2 * a * a + f1 * self.j_hat

    def do_step(self, t: float, h: float) -> None:
        if h != self._h:
            self._h = h
            self._gains = tracking_gains(self.bandwidth, h)
        lv, la, lj = self._gains
        v, a, j = self.v_hat, self.a_hat, self.j_hat
        v += h * (a + 0.5 * h * j)
        a += h * j
        r = self.xc_dot - v
        self.v_hat = v + lv * r
        self.a_hat = a + la * r
        self.j_hat = j + lj * r
        self._output()
