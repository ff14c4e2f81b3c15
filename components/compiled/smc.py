"""The sliding mode controller (paper Section 3.1, Eqs 19-25 corrected) compiled with numba.

The same control law as components.smc.SlidingModeController (its docstring is the reference), with the same
expressions in the same order, so the compiled controller gives the Python one's numbers byte for byte:

    e = F_hat - F_d,   e_dot = n1 xv_hat - n2 xc_dot - n3 F_hat + n4 + d_hat - F_d_dot,   s = c e + e_dot
    u = -(o1 xv_hat - o2 xc_dot - o3 F_hat + o4 + (c - n3) d_hat - c F_d_dot - F_d_ddot - a n2 xc_ddot
          + K sw(s)) / o5,   |u| <= u_max
    delay = 1: the output u is the previous period's command (one-sample computation delay)

`surface`, `switch`, `control` and `applied` are shared with the compiled RBF-SMC (components.compiled.rbf_smc).
"""
from __future__ import annotations

import numpy as np
from numba import carray, cfunc, njit

from components.smc import SlidingModeController

from .base import STEP_SIGNATURE, CompiledComponent

# state slots
(SIZE, C, K, PHI, USE_ACC, U_MAX, N1, N2, N3, N4, O1, O2, O3, O4, CN3, INV_O5, DELAY, U_NEXT, N_STATE) = range(19)
F_HAT, XV_HAT, XC_DOT, XC_DDOT, D_HAT, F_D, F_D_DOT, F_D_DDOT = range(8)      # inputs
U, S, E, E_DOT = range(4)                                                     # outputs


@njit(cache=True)
def surface(s, i):
    """(e, e_dot, s) of Eqs 19, 20 (SlidingModeController.surface)."""
    F = i[F_HAT]
    e = F - i[F_D]
    e_dot = s[N1] * i[XV_HAT] - s[N2] * i[XC_DOT] - s[N3] * F + s[N4] + i[D_HAT] - i[F_D_DOT]
    return e, e_dot, s[C] * e + e_dot


@njit(cache=True)
def switch(s, sv):
    """sgn(s), or sat(s/phi) with a boundary layer."""
    phi = s[PHI]
    if phi > 0.0:
        x = sv / phi
        return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
    return 1.0 if sv > 0.0 else (-1.0 if sv < 0.0 else 0.0)


@njit(cache=True)
def control(s, i, gain, sw):
    """Eq 25 / Eq 29: u = -(bracket + gain sw) / o5, saturated."""
    bracket = (s[O1] * i[XV_HAT] - s[O2] * i[XC_DOT] - s[O3] * i[F_HAT] + s[O4]
               + s[CN3] * i[D_HAT] - s[C] * i[F_D_DOT] - i[F_D_DDOT] - s[USE_ACC] * s[N2] * i[XC_DDOT])
    u = -(bracket + gain * sw) * s[INV_O5]
    um = s[U_MAX]
    return um if u > um else (-um if u < -um else u)


@njit(cache=True)
def applied(s, u):
    """The command output now: u, or (delay = 1) the one computed a period ago (SlidingModeController._apply)."""
    if s[DELAY] != 0.0:
        previous = s[U_NEXT]
        s[U_NEXT] = u
        return previous
    return u


@njit(cache=True)
def step(t, h, s, i, o):
    e, e_dot, sv = surface(s, i)
    o[E] = e
    o[E_DOT] = e_dot
    o[S] = sv
    o[U] = applied(s, control(s, i, s[K], switch(s, sv)))
    return 0


@cfunc(STEP_SIGNATURE, cache=True)
def kernel(t, h, state, inputs, outputs):
    return step(t, h, carray(state, N_STATE), carray(inputs, 8), carray(outputs, 4))


def controller_state(c: SlidingModeController, size: int) -> np.ndarray:
    """The state slots of the SMC law, from the coefficients the Python controller derives in exit_initialization."""
    c.update_coefficients()
    phi, n, o1, o2, o3, o4, cn3, inv_o5 = c.law_coefficients()
    s = np.zeros(size)
    s[C], s[PHI], s[USE_ACC], s[U_MAX], s[DELAY] = c.c, phi, c.use_acceleration, c.u_max, c.delay
    s[N1:N4 + 1] = n
    s[O1], s[O2], s[O3], s[O4], s[CN3], s[INV_O5] = o1, o2, o3, o4, cn3, inv_o5
    return s


class SlidingModeControllerCompiled(CompiledComponent, SlidingModeController):
    """SlidingModeController with its step compiled (numba)."""

    kernel = kernel
    LIVE = {"c": C, "K": K, "use_acceleration": USE_ACC, "u_max": U_MAX}

    def exit_initialization(self) -> None:
        s = controller_state(self, N_STATE)
        s[K] = self.K
        self._install(s)
        self._outputs[:] = 0.0
