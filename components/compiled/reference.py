"""The desired-force generators (paper Section 4, and Appendix A Eq A5) compiled with numba.

The same formulas as components.reference (its docstring is the reference), with the same expressions in the same
order and the C library's sin and cos, which Python's math module calls too, so the numbers are equal byte for
byte:

    SineReference:  F_d = offset + A sin(w t + phase), F_d_dot = A w cos(w t + phase), F_d_ddot = -w^2 A sin(...)
    GaitReference:  Eq A5, F_r = m g r sin(phi) / M(phi) along the 4-harmonic ankle profile phi(t), with the moment
                    arm M of Eqs A3-A4 and exact derivatives.

Each outputs the value at t when stepped from t (a discrete-time source, components.reference).
"""
from __future__ import annotations

import math

import numpy as np
from numba import carray, cfunc, njit

from components.reference import GaitReference, SineReference
from components.reference import moment_arm as plain_moment_arm

from .base import STEP_SIGNATURE, CompiledComponent

moment_arm = njit(cache=True)(plain_moment_arm)                      # Eqs A3-A4: the Python function, compiled
F_D, F_D_DOT, F_D_DDOT = range(3)                                   # the sine's outputs
(SIZE, AMPLITUDE, PHASE, OFFSET, W, N_SINE) = range(6)              # the sine's state slots


@njit(cache=True)
def sine(t, s, o):
    w = s[W]
    a = w * t + s[PHASE]
    sa = s[AMPLITUDE] * math.sin(a)
    o[F_D] = s[OFFSET] + sa
    o[F_D_DOT] = s[AMPLITUDE] * w * math.cos(a)
    o[F_D_DDOT] = -w * w * sa
    return 0


@cfunc(STEP_SIGNATURE, cache=True)
def sine_kernel(t, h, state, inputs, outputs):
    return sine(t, carray(state, N_SINE), carray(outputs, 3))


class SineReferenceCompiled(CompiledComponent, SineReference):
    """SineReference with its step compiled (numba)."""

    kernel = sine_kernel
    LIVE = {"amplitude": AMPLITUDE, "phase": PHASE, "offset": OFFSET}

    def exit_initialization(self) -> None:
        s = np.zeros(N_SINE)
        s[AMPLITUDE], s[PHASE], s[OFFSET] = self.amplitude, self.phase, self.offset
        s[W] = 2.0 * math.pi * self.frequency
        self._install(s)
        sine(self._t0, self._state, self._outputs)


# the gait reference: outputs (phi and M are declared before the forces) and state slots
G_PHI, G_M, G_F_D, G_F_D_DOT, G_F_D_DDOT = range(5)
(_, L1, L2, THETA, G, GW, A0, ANGLE_OFFSET, CYCLE_PHASE, STRIDE, HARM) = range(11)
HARMONICS = 4
N_GAIT = HARM + 2 * HARMONICS          # HARM: (a_n, b_n) for n = 1..4


@njit(cache=True)
def gait(t, s, o):
    """GaitReference._evaluate: angle(t), force(phi), chain rule."""
    W = s[GW]
    x = W * (t + s[CYCLE_PHASE] * s[STRIDE])
    phi = s[A0] + s[ANGLE_OFFSET]
    dphi = 0.0
    ddphi = 0.0
    for k in range(HARMONICS):
        n = k + 1
        a = s[HARM + 2 * k]
        b = s[HARM + 2 * k + 1]
        c = math.cos(n * x)
        sn = math.sin(n * x)
        nw = n * W
        phi += a * c + b * sn
        dphi += nw * (b * c - a * sn)
        ddphi -= nw * nw * (a * c + b * sn)
    _, M, dM, ddM = moment_arm(phi, s[L1], s[L2], s[THETA])
    # force(phi): Eq A5
    Gm = s[G]
    sp = math.sin(phi)
    cp = math.cos(phi)
    N = cp * M - sp * dM
    dN = -sp * (M + ddM)
    F = Gm * sp / M
    dF = Gm * N / (M * M)
    ddF = Gm * (dN * M - 2.0 * N * dM) / (M * M * M)
    o[G_PHI] = phi
    o[G_M] = M
    o[G_F_D] = F
    o[G_F_D_DOT] = dF * dphi
    o[G_F_D_DDOT] = ddF * dphi * dphi + dF * ddphi
    return 0


@cfunc(STEP_SIGNATURE, cache=True)
def gait_kernel(t, h, state, inputs, outputs):
    return gait(t, carray(state, N_GAIT), carray(outputs, 5))


class GaitReferenceCompiled(CompiledComponent, GaitReference):
    """GaitReference with its step compiled (numba)."""

    kernel = gait_kernel
    LIVE = {"angle_offset": ANGLE_OFFSET, "cycle_phase": CYCLE_PHASE, "stride_period": STRIDE}

    def exit_initialization(self) -> None:
        GaitReference.exit_initialization(self)     # the constants, derived by the Python reference
        for name in self.output_names:              # ... which also evaluated into attributes: the arrays hold them
            self.__dict__.pop(name, None)
        s = np.zeros(N_GAIT)
        s[L1], s[L2], s[THETA], s[G], s[GW], s[A0] = self._l1, self._l2, self._theta, self._G, self._W, self._a0
        for k, (_, a, b) in enumerate(self._harm):
            s[HARM + 2 * k], s[HARM + 2 * k + 1] = a, b
        for name, slot in self.LIVE.items():
            s[slot] = getattr(self, name)
        self._install(s)
        gait(self._t0, self._state, self._outputs)
