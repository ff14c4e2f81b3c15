"""Sliding mode force control on the two-chamber model with the measured chamber pressures (issue 29).

The SMC of Eqs 19-25 (components/smc.py) is designed on Eq 15, the reduced model: one load-force state with the
constant flow gain n1. On the physical plant (fmus/servo_cylinder, docs/model.md "Physical plant") the flow gain
of each metering edge follows the orifice law, K_v sqrt(dp), so it depends on the chamber pressures and on the
direction of the spool. Hydraulic force controllers therefore measure p_1 and p_2 and invert the flow law
(e.g. Jelali & Kroll, "Hydraulic Servo-systems", 2003, ch. 7; Merritt, ch. 3). This controller keeps the paper's
sliding surface and reaching law and evaluates them on the two-chamber model of Eqs 3-6 and 8 with the measured
pressures, instead of Eq 15:

    F      = A1 p_1 - A2 p_2                                                                   Eq 8
    F_dot  = f(p, x_v, v, x_c) = a(p, v, x_c) + b(p, x_c, sgn x_v) x_v                         Eqs 3-6
    b      = beta K_v (A1 r_1 / V_1 + A2 r_2 / V_2),   r_1 = r(p_s - p_1), r_2 = r(p_2) for x_v >= 0,
                                                       r_1 = r(p_1),       r_2 = r(p_s - p_2) for x_v < 0
    e = F - F_d,   e_dot = f - F_d_dot,   s = c e + e_dot                                       Eqs 19-20
    s_dot = c e_dot + D + b x_v_dot - F_d_ddot,   D = df/dt at fixed x_v                        Eq 22 (corrected)

a contains the laminar null leakage of the four edges, the leakage C_in, C_ex and the piston flows A_i v; r is
the orifice root with its laminar region p_tr, K_v = theta K_q / sqrt(p_s/2), exactly as docs/model.md states them
for the plant. D, the drift of f along the motion at a fixed spool, is the forward difference of f over 1 us along
(p_dot, xc_ddot, xc_dot), with p_dot from Eqs 3-6 (the volumes' own change in D is dropped: A_i v / V_i < 4 % of
D at the gait's speeds). sw is sgn(s), or sat(s / boundary_layer).

Sampled-data reaching law (a deviation from Eq 25, which is continuous-time and lags when evaluated once per
sample against a spool with tau = 3.5 ms). The command u is held over the sample T; the spool then travels
dx = k_s u - x_v times (1 - E) by the sample's end, E = exp(-T/tau), and its integral is dx (T - tau (1 - E)).
With f growing by D over the sample, the surface at t + T is

    s(t + T) = c (e + T e_dot + T^2 w / 2) + e_dot + T w + b dx (c (T - tau (1 - E)) + 1 - E),  w = D - F_d_ddot

and u is the command that makes it s - T K sw(s) (Eq 25's reaching law, one sample ahead), |u| <= u_max.

Flow-gain estimate (an addition): the difference of two large terms, valve flow and piston flow, makes e_dot
sensitive to the valve's flow gain (5 % of it at 0.2 m/s is 8e4 N/s, 270 N of error through s = c e + e_dot).
theta, the valve's flow gain over the assumed K_q, follows the controller's own one-step force prediction error
r = F(t) - F_predicted(t) by a normalised gradient step, theta += flow_gain_rate r g / (g^2 + (0.5 N)^2), g the
prediction's sensitivity to theta (the valve's share of the last step's force change); theta stays in [0.5, 2].

The spool position is the controller's own model of Eq 13 driven by the commands it sent (exact for a
piecewise-constant command: x_v <- x_v e^(-h/tau) + k_s u (1 - e^(-h/tau))), so no observer is needed; F comes
from the pressures, so the loop controls the hydraulic force F_L, and delivered-force control comes from the
friction compensation of the target (components/friction_compensation.py) as in the rig and gait scenarios.
"""
from __future__ import annotations

import math

from cosim.core.errors import ConfigError
from cosim.core.python_component import PythonComponent

from .hydraulics import HYDRAULIC_PARAMETERS

# the assumed hydraulics: those of the reduced model's controllers with C_t split into C_in and C_ex (the chambers
# see them apart, Eqs 3-6), plus the orifice law's laminar transition
_PARAMETERS = tuple(p for p in HYDRAULIC_PARAMETERS if p[0] != "C_t") + (
    ("C_in", 1.0e-14, "m3/(s.Pa)", "internal leakage"),
    ("C_ex", 1.0e-14, "m3/(s.Pa)", "external leakage of each chamber"),
    ("p_tr", 2.0e5, "Pa", "laminar transition pressure drop of the orifice law"),
)
_DRIFT_STEP = 1e-6      # s, the forward difference of f along the motion
_FLOW_STEP_FLOOR = 0.5    # N: below this force change per step by the valve the flow-gain estimate does not move
_MIN_GAIN = 1e-6        # of b at p_1 = p_2 = p_s/2: below it the valve has no authority (a chamber at a limit)


def root(dp: float, p_tr: float) -> float:
    """sgn(dp) sqrt(|dp|), with the odd cubic sqrt(p_tr) (5 z - z^3) / 4, z = dp / p_tr, for |dp| < p_tr."""
    if abs(dp) >= p_tr:
        return math.sqrt(dp) if dp > 0.0 else -math.sqrt(-dp)
    z = dp / p_tr
    return math.sqrt(p_tr) * z * (5.0 - z * z) * 0.25


class PressureFeedbackSMC(PythonComponent):
    """SMC of Eqs 19-25 on the two-chamber model (Eqs 3-8) with the measured chamber pressures."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("p_1", "input", 3.0e6, unit="Pa", description="measured cap-side chamber pressure")
        d("p_2", "input", 3.0e6, unit="Pa", description="measured rod-side chamber pressure")
        d("x_c", "input", 0.0, unit="m", description="measured piston position (chamber volumes)")
        d("xc_dot", "input", 0.0, unit="m/s", description="measured piston velocity")
        d("xc_ddot", "input", 0.0, unit="m/s2", description="piston acceleration (known trajectory or accelerometer)")
        d("F_d", "input", 0.0, unit="N", description="desired hydraulic force")
        d("F_d_dot", "input", 0.0, unit="N/s", description="first derivative of the desired force")
        d("F_d_ddot", "input", 0.0, unit="N/s2", description="second derivative of the desired force")
        d("c", "parameter", 300.0, unit="1/s", description="sliding surface slope, s = c e + e_dot")
        d("K", "parameter", 6.0e8, unit="N/s2", description="switching gain")
        d("boundary_layer", "parameter", 1.0e6, unit="N/s", description="boundary layer on s; 0: sgn(s)")
        d("flow_gain_rate", "parameter", 0.2, unit="1",
          description="step size of the flow-gain estimate theta (normalised; 0: theta = 1, no estimate)")
        d("u_max", "parameter", 10.0e-3, unit="A", description="command saturation (valve rated current)")
        d("sample_period", "parameter", 1e-3, unit="s", description="period of the spool model's update")
        for pname, start, unit, description in _PARAMETERS:
            d(pname, "parameter", start, unit=unit, description="assumed " + description)
        d("u", "output", 0.0, unit="A", description="valve command current")
        d("s", "output", 0.0, unit="N/s", description="sliding variable")
        d("e", "output", 0.0, unit="N", description="force error F - F_d, F = A1 p_1 - A2 p_2")
        d("x_v", "output", 0.0, unit="A", description="modelled spool position (Eq 13)")
        d("b", "output", 0.0, unit="N/(s.A)", description="flow gain of dF/dt per spool position at the measured pressures")
        d("theta", "output", 1.0, unit="1", description="estimated valve flow gain over the assumed K_q")

    def exit_initialization(self) -> None:
        if not self.tau > 0.0 or not self.sample_period > 0.0 or not self.p_tr > 0.0:
            raise ConfigError(f"{self.name}: tau = {self.tau!r}, sample_period = {self.sample_period!r} and p_tr = "
                              f"{self.p_tr!r} must be positive")
        self._K_v = self.K_q / math.sqrt(0.5 * self.p_s)
        self._decay = math.exp(-self.sample_period / self.tau)
        self._hold_integral = self.sample_period - self.tau * (1.0 - self._decay)
        self._b_min = _MIN_GAIN * self.beta * self.K_q * (self.A1 + self.A2) / self.V0
        self.u = self.s = self.e = self.x_v = 0.0
        self.b = 0.0
        self.theta = 1.0
        self._flow_step = 0.0
        self._predicted: float | None = None

    def rates(self, p1: float, p2: float, x_v: float, v: float, x_c: float) -> tuple[float, float, float, float]:
        """(dF/dt, b, dp_1/dt, dp_2/dt) of Eqs 3-6 and 8 at the given state (b on the side of sgn x_v)."""
        ps, tr, K_c, K_v = self.p_s, self.p_tr, self.K_c, self._K_v
        V1, V2 = self.V0 + self.A1 * x_c, self.V0 - self.A2 * x_c
        if x_v >= 0.0:
            r1, r2 = root(ps - p1, tr), root(p2, tr)
        else:
            r1, r2 = root(p1, tr), root(ps - p2, tr)
        cross = self.C_in * (p1 - p2)
        K_v *= self.theta
        q1 = K_v * r1 * x_v + K_c * (ps - 2.0 * p1)
        q2 = K_v * r2 * x_v + K_c * (2.0 * p2 - ps)
        dp1 = self.beta / V1 * (q1 - self.A1 * v - cross - self.C_ex * p1)
        dp2 = self.beta / V2 * (-q2 + self.A2 * v + cross - self.C_ex * p2)
        b = self.beta * K_v * (self.A1 * r1 / V1 + self.A2 * r2 / V2)
        return self.A1 * dp1 - self.A2 * dp2, b, dp1, dp2

    def switch(self, s: float) -> float:
        phi = self.boundary_layer
        if phi > 0.0:
            x = s / phi
            return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
        return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)

    def do_step(self, t: float, h: float) -> None:
        self.x_v = self.x_v * self._decay + self.k_s * self.u * (1.0 - self._decay)   # the last period's command
        p1, p2, x_v, v, x_c, a = self.p_1, self.p_2, self.x_v, self.xc_dot, self.x_c, self.xc_ddot
        F = self.A1 * p1 - self.A2 * p2
        T = self.sample_period
        if self._predicted is not None:          # the model error of the last step
            r = F - self._predicted
            g = self._flow_step                      # the valve's share of the last step's force change
            self.theta += self.flow_gain_rate * r * g / (g * g + _FLOW_STEP_FLOOR ** 2)
            self.theta = min(max(self.theta, 0.5), 2.0)
        f, b, dp1, dp2 = self.rates(p1, p2, x_v, v, x_c)
        dt = _DRIFT_STEP
        drift = (self.rates(p1 + dt * dp1, p2 + dt * dp2, x_v, v + dt * a, x_c + dt * v)[0] - f) / dt
        e = F - self.F_d
        e_dot = f - self.F_d_dot
        s = self.c * e + e_dot
        b = max(b, self._b_min)
        # s one sample ahead: without a new command, and per unit of spool travel k_s u - x_v (held command)
        c, w, G, H = self.c, drift - self.F_d_ddot, self._hold_integral, 1.0 - self._decay
        s_free = c * (e + T * e_dot + 0.5 * T * T * w) + e_dot + T * w
        target = s - T * self.K * self.switch(s)
        u = (x_v + (target - s_free) / (b * (c * G + H))) / self.k_s
        um = self.u_max
        self.u = um if u > um else (-um if u < -um else u)
        self._flow_step = b * (T * x_v + (self.k_s * self.u - x_v) * G) / self.theta
        self._predicted = F + T * f + 0.5 * T * T * drift + b * (self.k_s * self.u - x_v) * G
        self.e, self.s, self.b = e, s, b
