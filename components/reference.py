"""Desired-force generators: a sine (paper Section 4) and a gait-driven reference (paper Appendix A, Eq A5).

Timing convention (both classes): a discrete-time source at the controller rate. do_step(t, h) outputs the
value at t, the sample the controller uses over [t, t + h); exit_initialization sets the value at the start time.
With Gauss-Seidel the reference (no inputs) is stepped first, so the controller stepping from t reads F_d(t).
A recorded row at time t + h then holds F_d(t), as it holds the sensor's sample and the control computed at t
(docs/model.md, "Timing").

SineReference:  F_d = offset + A sin(2 pi f t + phase), with exact first and second derivatives.

GaitReference:  Eq A5, F_r = m g r sin(phi) / M(phi) (the cylinder force that balances gravity on the shank at
angle phi), with phi(t) a normal-gait ankle angle profile and M(phi) the moment arm of Eqs A1-A4:

    l1 = |r_od1|, l2 = |r_od2|, psi = phi + psi0, psi0 = atan2(x4, x3) - atan2(x2, x1)
    l(phi)^2 = l1^2 + l2^2 - 2 l1 l2 cos(psi)                                      (Eq A3)
    M(phi)   = l1 l2 sin(psi) / l(phi)  (= dl/dphi)                              (Eq A4: l2 sin(angle at d2))

(the same frame and atan2 form as the shank FMU, docs/model.md: d1 = (x1, x2) fixed to the frame, d2 = (x3, x4) on
the link at phi = 0; in the paper's axes psi0 = -(theta1 + theta2)). The geometry defaults are those of
components/shank.toml; a scenario must give the reference the same x1..x4, m, r, g as the shank.

The ankle profile is a 4-harmonic Fourier series (degrees, dorsiflexion positive, cycle fraction p = t/T):

    phi_deg(p) = a0 + sum_k a_k cos(2 pi k p) + b_k sin(2 pi k p)
    a0 = -2.149; (a1, b1) = (-0.581, 7.168); (a2, b2) = (2.851, -7.660); (a3, b3) = (-2.730, 1.000);
    (a4, b4) = (2.092, -0.543)

It is a least-squares fit to a periodic monotone (PCHIP) interpolation of the textbook key points of the
sagittal ankle angle in normal level walking (Perry & Burnfield, "Gait Analysis", and Winter, "Biomechanics and
Motor Control of Human Movement"): 0 deg at initial contact (0 %), -5 deg loading response (7 %), +5 deg mid
stance (30 %), +10 deg at heel off (48 %), -20 deg at toe off (62 %), -10 deg early swing (75 %), 0 deg from mid
swing (87 %) to the next contact. The fit ranges from -20.1 deg (65 %) to +11.1 deg (44 %), within 2.3 deg of the
interpolated key points. phi = angle_offset + gain * phi_deg (radians) is used as the shank angle of Eq 10
(shank inclination from vertical with the foot flat). Derivatives: exact, series derivatives propagated through
the analytic derivatives of sin(phi)/M(phi).
"""
from __future__ import annotations

import math

from cosim.core.python_component import PythonComponent

GAIT_COEFFICIENTS_DEG = (-2.149, (-0.581, 7.168), (2.851, -7.660), (-2.730, 1.000), (2.092, -0.543))


def _declare_outputs(c: PythonComponent) -> None:
    c.declare("F_d", "output", 0.0, unit="N", description="desired force")
    c.declare("F_d_dot", "output", 0.0, unit="N/s", description="first time derivative of F_d")
    c.declare("F_d_ddot", "output", 0.0, unit="N/s2", description="second time derivative of F_d")


class SineReference(PythonComponent):
    """F_d = offset + amplitude sin(2 pi frequency t + phase)."""

    compiled_variant = "components.compiled.reference:SineReferenceCompiled"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("amplitude", "parameter", 200.0, unit="N", description="amplitude")
        self.declare("frequency", "parameter", 2.0, unit="Hz", description="frequency")
        self.declare("phase", "parameter", 0.0, unit="rad", description="phase at t = 0")
        self.declare("offset", "parameter", 0.0, unit="N", description="constant offset")
        _declare_outputs(self)
        self._t0 = 0.0

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._t0 = start_time

    def exit_initialization(self) -> None:
        self._w = 2.0 * math.pi * self.frequency
        self._evaluate(self._t0)

    def _evaluate(self, t: float) -> None:
        w = self._w
        a = w * t + self.phase
        sa = self.amplitude * math.sin(a)
        self.F_d = self.offset + sa
        self.F_d_dot = self.amplitude * w * math.cos(a)
        self.F_d_ddot = -w * w * sa

    def do_step(self, t: float, h: float) -> None:
        self._evaluate(t)


def fourier_series(x: float, W: float, a0: float,
                   harmonics: tuple[tuple[int, float, float], ...]) -> tuple[float, float, float]:
    """(f, df/dt, d2f/dt2) of f = a0 + sum a_n cos(n x) + b_n sin(n x) with x = W t + const."""
    f = a0
    df = 0.0
    ddf = 0.0
    for n, a, b in harmonics:
        c = math.cos(n * x)
        s = math.sin(n * x)
        nw = n * W
        f += a * c + b * s
        df += nw * (b * c - a * s)
        ddf -= nw * nw * (a * c + b * s)
    return f, df, ddf


def moment_arm(phi: float, l1: float, l2: float, theta: float) -> tuple[float, float, float, float]:
    """(l, M, dM/dphi, d2M/dphi2) of Eqs A3-A4 with psi = phi - theta."""
    psi = phi - theta
    half_b = l1 * l2
    l = math.sqrt(l1 * l1 + l2 * l2 - 2.0 * half_b * math.cos(psi))
    M = half_b * math.sin(psi) / l
    p = half_b * math.cos(psi) - M * M
    dM = p / l
    dp = -M * l - 2.0 * M * dM
    ddM = (dp * l - p * M) / (l * l)
    return l, M, dM, ddM


class GaitCycle:
    """The part the gait components share: the cycle's parameters, the ankle angle profile phi(t) and the mounting
    geometry of Eqs A1-A4 (a mixin of PythonComponent subclasses; no state of its own)."""

    def declare_gait(self) -> None:
        d = self.declare
        d("x1", "parameter", -0.055, unit="m", description="frame mounting point d1, horizontal (Eq A1)")
        d("x2", "parameter", 0.26, unit="m", description="frame mounting point d1, vertical (Eq A1)")
        d("x3", "parameter", -0.055, unit="m", description="link mounting point d2 at phi = 0, horizontal (Eq A1)")
        d("x4", "parameter", -0.02, unit="m", description="link mounting point d2 at phi = 0, vertical (Eq A1)")
        d("stride_period", "parameter", 1.1, unit="s", description="duration of one gait cycle")
        d("angle_gain", "parameter", 1.0, unit="1", description="scales the gait angle profile")
        d("angle_offset", "parameter", 0.0, unit="rad", description="added to the scaled profile")
        d("cycle_phase", "parameter", 0.0, unit="1", description="gait-cycle fraction at t = 0")

    def init_gait(self) -> None:
        self._l1 = math.hypot(self.x1, self.x2)
        self._l2 = math.hypot(self.x3, self.x4)
        self._theta = -(math.atan2(self.x4, self.x3) - math.atan2(self.x2, self.x1))
        self._W = 2.0 * math.pi / self.stride_period
        k = math.pi / 180.0 * self.angle_gain
        a0, *harm = GAIT_COEFFICIENTS_DEG
        self._a0 = a0 * k
        self._harm = tuple((n + 1, a * k, b * k) for n, (a, b) in enumerate(harm))

    def cycle(self, t: float) -> float:
        """The phase W (t + cycle_phase T) of the Fourier series at time t."""
        return self._W * (t + self.cycle_phase * self.stride_period)

    def angle(self, t: float) -> tuple[float, float, float]:
        """(phi, phi_dot, phi_ddot) of the gait profile at time t."""
        return fourier_series(self.cycle(t), self._W, self._a0 + self.angle_offset, self._harm)


class GaitReference(GaitCycle, PythonComponent):
    """Eq A5 along a normal-gait ankle angle profile (see the module docstring for the numbers)."""

    compiled_variant = "components.compiled.reference:GaitReferenceCompiled"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("m", "parameter", 50.0, unit="kg", description="supported mass (Table 1)")
        d("g", "parameter", 9.81, unit="m/s2", description="gravity")
        d("r", "parameter", 0.25, unit="m", description="distance of the centre of mass from the ankle axis")
        self.declare_gait()
        d("phi", "output", 0.0, unit="rad", description="shank angle driving the reference")
        d("M", "output", 0.0, unit="m", description="moment arm at phi")
        _declare_outputs(self)
        self._t0 = 0.0

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._t0 = start_time

    def exit_initialization(self) -> None:
        self.init_gait()
        self._G = self.m * self.g * self.r
        self._evaluate(self._t0)

    def force(self, phi: float) -> tuple[float, float, float, float]:
        """(F_r, dF_r/dphi, d2F_r/dphi2, M) of Eq A5."""
        _, M, dM, ddM = moment_arm(phi, self._l1, self._l2, self._theta)
        G = self._G
        sp = math.sin(phi)
        cp = math.cos(phi)
        N = cp * M - sp * dM
        dN = -sp * (M + ddM)
        F = G * sp / M
        dF = G * N / (M * M)
        ddF = G * (dN * M - 2.0 * N * dM) / (M * M * M)
        return F, dF, ddF, M

    def _evaluate(self, t: float) -> None:
        phi, dphi, ddphi = self.angle(t)
        F, dF, ddF, M = self.force(phi)
        self.phi = phi
        self.M = M
        self.F_d = F
        self.F_d_dot = dF * dphi
        self.F_d_ddot = ddF * dphi * dphi + dF * ddphi

    def do_step(self, t: float, h: float) -> None:
        self._evaluate(t)


# Typical normal-gait ankle moment in N m per kg of body mass, plantarflexor positive, against the cycle fraction
# (the same cycle as the angle profile): an 8-harmonic least-squares fit of a periodic monotone (PCHIP)
# interpolation of the textbook key points (Winter, "Biomechanics and Motor Control of Human Movement", ch. 5):
# 0 at initial contact, -0.15 (a small dorsiflexor moment) at 4 %, 0 at 10 %, 0.45 at 20 %, 0.85 at 30 %, 1.25 at
# 40 %, the peak 1.5 at 48 %, 1.45 at 52 %, 0.9 at 57 %, 0.05 at toe off (62 %), 0 through swing. The fit is within
# 0.08 N m/kg of the key-point curve, peaks at 1.52 N m/kg (50 %) and stays within 0.05 of zero in swing.
ANKLE_MOMENT_COEFFICIENTS = (0.4373, (-0.6057, 0.3499), (0.1877, -0.2163), (-0.1555, -0.0054), (0.1002, -0.0035),
                             (-0.0358, -0.0529), (0.0176, 0.0307), (0.0132, -0.0302), (-0.0118, 0.0051))


class AnkleAssistReference(GaitCycle, PythonComponent):
    """Assist force: a fraction of the biological ankle moment along the gait cycle, over the moment arm.

        F_d = -assist m_body m_ankle(t) / M(phi(t))

    m_ankle(t) is the normal-gait ankle moment per kg (ANKLE_MOMENT_COEFFICIENTS), phi(t) the angle profile of
    GaitReference at the same cycle fraction and M(phi) the moment arm of Eqs A3-A4. A plantarflexor moment turns
    the joint towards negative phi, so with M > 0 the cylinder pulls (F_d < 0). F_d' and F_d'' are exact (chain
    rule through 1/M(phi)). Timing as SineReference: do_step(t, h) outputs the sample at t.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("assist", "parameter", 0.25, unit="1", description="fraction of the biological ankle moment")
        self.declare("body_mass", "parameter", 75.0, unit="kg", description="wearer's body mass")
        self.declare_gait()
        self.declare("phi", "output", 0.0, unit="rad", description="shank angle of the profile")
        self.declare("M", "output", 0.0, unit="m", description="moment arm at phi")
        self.declare("tau_d", "output", 0.0, unit="N.m", description="desired assist torque at the ankle")
        _declare_outputs(self)
        self._t0 = 0.0

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._t0 = start_time

    def exit_initialization(self) -> None:
        self.init_gait()
        a0, *harm = ANKLE_MOMENT_COEFFICIENTS
        k = -self.assist * self.body_mass
        self._moment = (a0 * k, tuple((n + 1, a * k, b * k) for n, (a, b) in enumerate(harm)))
        self._evaluate(self._t0)

    def _evaluate(self, t: float) -> None:
        phi, dphi, ddphi = self.angle(t)
        tau, dtau, ddtau = fourier_series(self.cycle(t), self._W, *self._moment)
        _, M, dM, ddM = moment_arm(phi, self._l1, self._l2, self._theta)
        w = 1.0 / M                                      # d/dphi: w' = -M'/M^2, w'' = (2 M'^2 - M M'')/M^3
        w1 = -dM * w * w
        w2 = (2.0 * dM * dM - M * ddM) * w * w * w
        dw = w1 * dphi
        ddw = w2 * dphi * dphi + w1 * ddphi
        self.phi = phi
        self.M = M
        self.tau_d = tau
        self.F_d = tau * w
        self.F_d_dot = dtau * w + tau * dw
        self.F_d_ddot = ddtau * w + 2.0 * dtau * dw + tau * ddw

    def do_step(self, t: float, h: float) -> None:
        self._evaluate(t)
