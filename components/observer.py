"""Sliding mode observer of the load force and the spool position (paper Section 2, Eqs 16-18).

Plant (Eq 16 = Eq 15 without the mechanics), output y = measured force:

    F_L' = n1 x_v - n2 xc_dot - n3 F_L + n4,     x_v' = (k_s u - x_v)/tau

Observer, Eq 17 corrected. The printed Eq 17 has both "+alpha F~" and "-eps2 F~" in the x_v equation: they act
on the same error F~ = F_hat - y, so they are one gain; it is called `eps2` here (eps2 = eps2_paper - alpha):

    F_hat'  = n1 xv_hat - n2 xc_dot - n3 F_hat + n4 - eps1 F~ - k1 sgn(F~)
    xv_hat' = (k_s u - xv_hat)/tau                  - eps2 F~ - k2 sgn(F~)

Error dynamics, Eq 18 corrected (the printed one keeps u, xc_dot and n4, which cancel). With F~ = F_hat - F_L,
x~ = xv_hat - x_v and exact measurement (y = F_L):

    F~' = -(n3 + eps1) F~ + n1 x~ - k1 sgn(F~)
    x~' = -eps2 F~ - x~/tau       - k2 sgn(F~)

The linear part has the characteristic polynomial l^2 + (n3 + eps1 + 1/tau) l + (n3 + eps1)/tau + n1 eps2,
stable for eps1 > -n3 and eps2 > -(n3 + eps1)/(n1 tau).

Discretisation at the sample period h (= the step the component is called with). n3 ~ 2000 1/s and
eps1 of the order of 1/h make explicit Euler at 1 ms unstable, so the observer is a predictor-corrector
("current" estimator):

  1. prediction: the nominal linear model (Eq 16) is propagated exactly over [t-h, t] (zero-order hold of u,
     the velocity taken as the mean of its samples at t-h and t, matrix exponential computed once in
     exit_initialization);
  2. correction with the newest measurement y(t): the correction terms of Eq 17 integrated over one period,
     z <- z - h [eps1 F~ + k1 sgn F~,  eps2 F~ + k2 sgn F~] with F~ = F_hat_pred - y(t).

Lumped-disturbance estimate (an addition, not in the paper; off with eps3 = 0). The printed observer has no
integral action: with the plant's K_q or K_c off by 20 % the model-based force derivative the controller uses is
wrong by ~1e5 N/s and the tracking error settles near that offset divided by c (tens of N; see the robustness
table of the report). With eps3 > 0 the observer adds a constant-disturbance state to Eq 16,

    F_hat' = ... + d_hat,        d_hat' = -eps3 F~

(discretised like n4: held over the step, corrected with h eps3 F~), and outputs d_hat; the controllers add it to
their model of dF_L/dt (components/smc.py).

Friction compensation of the measurement (an addition, not in the paper). A rod load cell measures
F_rod = F_L - F_f (Eq A6 corrected), not the F_L of Eq 16; the difference is the friction of Eq 12, which with
Table 1's b = 1e4 N.s/m reaches 100-500 N at the piston velocities of the scenarios. With the assumed friction
parameters F_c_hat, F_s_hat, v_s_hat, b_hat the observer uses y = F_meas + F_f_hat(xc_dot) as its measurement of
F_L (Eq 12 with the even Stribeck exponent). All four are 0 by default: the paper's observer, y = F_meas.

The discrete error dynamics are z~(k) = (I - h L C) Phi z~(k-1) (+ switching), which requires |1 - h eps1| < 1
roughly; h*eps1 = 1 makes F_hat equal to the measurement (deadbeat, suitable for ideal sensing), smaller
values filter sensor noise. The input `u` must be the command that was applied over [t-h, t], i.e. the
controller's output from the previous step: run the observer before the controller in the same step.
"""
from __future__ import annotations

import math

from cosim.core.python_component import PythonComponent

from .hydraulics import component_coefficients, declare_hydraulic_parameters


def zoh(n1: float, n3: float, tau: float, h: float) -> tuple[float, float, float, float, float, float]:
    """The entries (p11, p12, p22, g11, g12, g21) of the exact zero-order-hold discretisation of Eq 16 over h, in
    closed form (p21 = g22 = 0). With a = -n3, b = -1/tau:

        Phi   = [[e^(a h), n1 D], [0, e^(b h)]],  D = (e^(a h) - e^(b h))/(a - b) = e^(b h) int_0^h e^((a - b) s) ds
        Gamma = S B,  S = int_0^h e^(A s) ds = [[S11, n1 (D - S11)/b], [0, S22]],  B = [[0, 1], [1/tau, 0]]

    No division by a - b or a: valid where the eigenvalues meet and without leakage, exact to 1e-16 (scipy's
    expm loses up to 1e-12 where they nearly meet). The compiled observer runs this same function through numba,
    so both give the same bits."""
    a, b = -n3, -1.0 / tau
    ea, eb = math.exp(a * h), math.exp(b * h)
    d = eb * (h if a == b else math.expm1((a - b) * h) / (a - b))
    s11 = h if a == 0.0 else math.expm1(a * h) / a
    s22 = h if b == 0.0 else math.expm1(b * h) / b
    return ea, n1 * d, eb, n1 * (d - s11) / b / tau, s11, s22 / tau


def discretise(n1: float, n3: float, tau: float, h: float) -> tuple[tuple, tuple]:
    """(Phi, Gamma) of zoh() as nested tuples: z(k) = Phi z(k-1) + Gamma w, z = [F, x_v], w = [k_s u, n4 - n2
    xc_dot]."""
    p11, p12, p22, g11, g12, g21 = zoh(n1, n3, tau, h)
    return ((p11, p12), (0.0, p22)), ((g11, g12), (g21, 0.0))


class SlidingModeObserver(PythonComponent):
    """Estimates F_L and x_v from the measured force, the command and the measured piston velocity."""

    compiled_variant = "components.compiled.observer:SlidingModeObserverCompiled"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("F_meas", "input", 0.0, unit="N", description="measured force y")
        d("u", "input", 0.0, unit="A", description="valve command applied over the last period")
        d("xc_dot", "input", 0.0, unit="m/s", description="measured piston velocity")
        d("eps1", "parameter", 1000.0, unit="1/s", description="linear correction gain of F_hat")
        d("eps2", "parameter", 0.0, unit="A/(N.s)",
          description="linear correction gain of xv_hat (the paper's eps2 - alpha)")
        d("k1", "parameter", 0.0, unit="N/s", description="switching gain on F_hat")
        d("k2", "parameter", 0.0, unit="A/s", description="switching gain on xv_hat")
        d("eps3", "parameter", 0.0, unit="1/s2",
          description="gain of the lumped-disturbance estimate d_hat (0: none, the paper's observer)")
        d("F_c_hat", "parameter", 0.0, unit="N", description="assumed Coulomb friction (measurement compensation)")
        d("F_s_hat", "parameter", 0.0, unit="N", description="assumed stiction force (measurement compensation)")
        d("v_s_hat", "parameter", 0.01, unit="m/s", description="assumed Stribeck velocity")
        d("b_hat", "parameter", 0.0, unit="N.s/m", description="assumed viscous friction (measurement compensation)")
        d("F0", "parameter", 0.0, unit="N", description="initial estimate of F_L")
        d("xv0", "parameter", 0.0, unit="A", description="initial estimate of x_v")
        declare_hydraulic_parameters(self)
        d("F_hat", "output", 0.0, unit="N", description="estimated load force")
        d("xv_hat", "output", 0.0, unit="A", description="estimated spool position")
        d("d_hat", "output", 0.0, unit="N/s", description="estimated lumped model error of dF_L/dt")
        d("F_tilde", "output", 0.0, unit="N", description="output error F_hat_pred - F_meas")

    def exit_initialization(self) -> None:
        self._configured_h = None
        n1, n2, n3, n4 = component_coefficients(self)
        self._n = (n1, n2, n3, n4)
        self.F_hat = self.F0
        self.xv_hat = self.xv0
        self.F_tilde = 0.0
        self.d_hat = 0.0
        self._v_prev = self.xc_dot
        self._friction = bool(self.F_c_hat or self.F_s_hat or self.b_hat)

    def _configure(self, h: float) -> None:
        n1, n2, n3, n4 = self._n
        (p11, p12), (p21, p22) = (Phi := discretise(n1, n3, self.tau, h))[0]
        self._Phi = (p11, p12, p21, p22)
        (g11, g12), (g21, g22) = Phi[1]
        self._Gam = (g11, g12, g21, g22)
        self._h_eps1 = h * self.eps1
        self._h_eps2 = h * self.eps2
        self._h_k1 = h * self.k1
        self._h_k2 = h * self.k2
        self._h_eps3 = h * self.eps3
        self._configured_h = h

    def do_step(self, t: float, h: float) -> None:
        if h != self._configured_h:
            self._configure(h)
        p11, p12, p21, p22 = self._Phi
        g11, g12, g21, g22 = self._Gam
        n1, n2, n3, n4 = self._n
        v = self.xc_dot
        w1 = self.k_s * self.u
        w2 = n4 - n2 * 0.5 * (v + self._v_prev)
        self._v_prev = v
        F = self.F_hat
        x = self.xv_hat
        dh = self.d_hat
        Fp = p11 * F + p12 * x + g11 * w1 + g12 * (w2 + dh)
        xp = p21 * F + p22 * x + g21 * w1 + g22 * w2
        y = self.F_meas
        if self._friction:
            sv = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
            q = v / self.v_s_hat
            y += (self.F_c_hat + (self.F_s_hat - self.F_c_hat) * math.exp(-q * q)) * sv + self.b_hat * v
        err = Fp - y
        sg = 1.0 if err > 0.0 else (-1.0 if err < 0.0 else 0.0)
        self.F_tilde = err
        self.F_hat = Fp - self._h_eps1 * err - self._h_k1 * sg
        self.xv_hat = xp - self._h_eps2 * err - self._h_k2 * sg
        self.d_hat = dh - self._h_eps3 * err
