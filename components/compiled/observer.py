"""The sliding mode observer (paper Section 2, Eqs 16-18, Eq 17 corrected) compiled with numba.

The same predictor-corrector as components.observer.SlidingModeObserver (its docstring is the reference):
prediction with the exact zero-order-hold discretisation of Eq 16 over the step h, correction with the newest
measurement y(t) (optionally friction-compensated, Eq 12), and the optional lumped-disturbance state d_hat.

The discretisation (Phi, Gamma) is computed inside the compiled step when h changes, by the Python observer's own
closed form (components.observer.zoh, compiled by numba here), so the compiled observer gives the Python one's
numbers byte for byte.
"""
from __future__ import annotations

import math

import numpy as np
from numba import carray, cfunc, njit

from components.hydraulics import component_coefficients
from components.observer import SlidingModeObserver, zoh

from .base import STEP_SIGNATURE, CompiledComponent

# state slots
(SIZE, N1, N2, N3, N4, K_S, TAU, EPS1, EPS2, K1, K2, EPS3, F_C_HAT, F_S_HAT, V_S_HAT, B_HAT, FRICTION, H_CONF,
 P11, P12, P22, G11, G12, G21, HE1, HE2, HK1, HK2, HE3, V_PREV, N_STATE) = range(31)
F_MEAS, U, XC_DOT = range(3)                      # inputs
F_HAT, XV_HAT, D_HAT, F_TILDE = range(4)          # outputs


_zoh = njit(cache=True)(zoh)


@njit(cache=True)
def discretise(s, h):
    """Phi, Gamma of the nominal model (Eq 16) and the correction gains for the step h, into the state."""
    s[P11], s[P12], s[P22], s[G11], s[G12], s[G21] = _zoh(s[N1], s[N3], s[TAU], h)
    s[HE1], s[HE2], s[HK1], s[HK2], s[HE3] = h * s[EPS1], h * s[EPS2], h * s[K1], h * s[K2], h * s[EPS3]
    s[H_CONF] = h


@njit(cache=True)
def step(t, h, s, i, o):
    """SlidingModeObserver.do_step (p21 = g22 = 0 exactly: their terms are left out)."""
    if h != s[H_CONF]:
        discretise(s, h)
    v = i[XC_DOT]
    w1 = s[K_S] * i[U]
    w2 = s[N4] - s[N2] * 0.5 * (v + s[V_PREV])
    s[V_PREV] = v
    F = o[F_HAT]
    x = o[XV_HAT]
    dh = o[D_HAT]
    Fp = s[P11] * F + s[P12] * x + s[G11] * w1 + s[G12] * (w2 + dh)
    xp = s[P22] * x + s[G21] * w1
    y = i[F_MEAS]
    if s[FRICTION] != 0.0:
        sv = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        q = v / s[V_S_HAT]
        y += (s[F_C_HAT] + (s[F_S_HAT] - s[F_C_HAT]) * math.exp(-q * q)) * sv + s[B_HAT] * v
    err = Fp - y
    sg = 1.0 if err > 0.0 else (-1.0 if err < 0.0 else 0.0)
    o[F_TILDE] = err
    o[F_HAT] = Fp - s[HE1] * err - s[HK1] * sg
    o[XV_HAT] = xp - s[HE2] * err - s[HK2] * sg
    o[D_HAT] = dh - s[HE3] * err
    return 0


@cfunc(STEP_SIGNATURE, cache=True)
def kernel(t, h, state, inputs, outputs):
    return step(t, h, carray(state, N_STATE), carray(inputs, 3), carray(outputs, 4))


class SlidingModeObserverCompiled(CompiledComponent, SlidingModeObserver):
    """SlidingModeObserver with its step compiled (numba)."""

    kernel = kernel
    LIVE = {"k_s": K_S, "tau": TAU, "eps1": EPS1, "eps2": EPS2, "k1": K1, "k2": K2, "eps3": EPS3,
            "F_c_hat": F_C_HAT, "F_s_hat": F_S_HAT, "v_s_hat": V_S_HAT, "b_hat": B_HAT}

    def exit_initialization(self) -> None:
        s = np.zeros(N_STATE)
        s[N1:N4 + 1] = component_coefficients(self)
        for name, slot in self.LIVE.items():
            s[slot] = float(getattr(self, name))
        s[FRICTION] = float(bool(self.F_c_hat or self.F_s_hat or self.b_hat))
        s[H_CONF] = math.nan                     # discretised at the first step, for its h
        s[V_PREV] = self._inputs[XC_DOT]
        self._install(s)
        self._outputs[:] = (self.F0, self.xv0, 0.0, 0.0)
