"""The RBF-network sliding mode controller (paper Section 3.2, Eqs 26-32 corrected) compiled with numba.

The same network and learning as components.rbf_smc.RBFSlidingModeController (its docstring is the reference),
in one pass over the nodes per step, node j:

    h_j = exp(-((c_j - e/scale_e)^2 + (c_j - e_dot/scale_edot)^2) / (2 b^2))        (Eq 26)
    K-hat = max(K_min, sum_j W_j h_j + bias)                                        (Eq 27, summed in node order)
    W_j <- W_j + momentum (W_j - W_j,prev) + eta e sw(s) h_j                          (Eq 32, dE/dW = -e sw h)
           [- leakage h W_j,prev]                                                   (sigma-modification option)

with the running input scales of the `scale_tau` option,
and the control law of Eq 29 (the SMC's, components.compiled.smc). The expressions and their order are the
Python controller's (which also sums in node order with the C library's exp), so the numbers are equal byte for
byte on every CPU; the tests check it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import carray, cfunc, njit

from components.rbf_smc import RBFSlidingModeController

from . import smc
from .base import STEP_SIGNATURE, CompiledComponent
from .smc import applied, control, controller_state, surface, switch

# state slots after the SMC's; then the centres, the weights and the previous weights, N_NODES values each
(N_NODES, INV2B2, INV_SE, INV_SD, BIAS, ETA, MOMENTUM, K_MIN, SCALE_TAU, SCALE_E, SCALE_EDOT, MS_E, MS_D, LEAKAGE,
 NODES) = range(smc.N_STATE, smc.N_STATE + 15)
K, U, S, E, E_DOT = range(5)                     # outputs (K-hat is declared first)


@njit(cache=True)
def step(t, h, s, i, o):
    e, e_dot, sv = surface(s, i)
    o[E] = e
    o[E_DOT] = e_dot
    o[S] = sv
    sw = switch(s, sv)
    if s[SCALE_TAU] > 0.0:                       # RBFSlidingModeController.rescale
        a = h / s[SCALE_TAU]
        s[MS_E] += a * (e * e - s[MS_E])
        s[MS_D] += a * (e_dot * e_dot - s[MS_D])
        se = 2.0 * math.sqrt(s[MS_E])
        sd = 2.0 * math.sqrt(s[MS_D])
        s[INV_SE] = 1.0 / (se if se > s[SCALE_E] else s[SCALE_E])
        s[INV_SD] = 1.0 / (sd if sd > s[SCALE_EDOT] else s[SCALE_EDOT])
    n = int(s[N_NODES])
    ce, cd, w0, wp0 = NODES, NODES + n, NODES + 2 * n, NODES + 3 * n
    ze = e * s[INV_SE]
    zd = e_dot * s[INV_SD]
    m = -s[INV2B2]
    learn = sw != 0.0 and e != 0.0
    rate = s[ETA] * e * sw
    momentum = s[MOMENTUM]
    leak = s[LEAKAGE] * h
    acc = 0.0
    for j in range(n):
        a = s[ce + j] - ze
        b = s[cd + j] - zd
        hj = math.exp((a * a + b * b) * m)
        w = s[w0 + j]
        acc += w * hj
        dw = (w - s[wp0 + j]) * momentum
        s[wp0 + j] = w
        w = w + dw
        if learn:
            w = w + hj * rate
        if leak > 0.0:
            w = w - s[wp0 + j] * leak
        s[w0 + j] = w
    k = acc + s[BIAS]
    gain = k if k > s[K_MIN] else s[K_MIN]
    o[K] = gain
    o[U] = applied(s, control(s, i, gain, sw))
    return 0


@cfunc(STEP_SIGNATURE, cache=True)
def kernel(t, h, state, inputs, outputs):
    return step(t, h, carray(state, int(state[smc.SIZE])), carray(inputs, 8), carray(outputs, 5))


class RBFSlidingModeControllerCompiled(CompiledComponent, RBFSlidingModeController):
    """RBFSlidingModeController with its step compiled (numba)."""

    kernel = kernel
    LIVE = {"c": smc.C, "use_acceleration": smc.USE_ACC, "u_max": smc.U_MAX, "bias": BIAS, "eta": ETA,
            "momentum": MOMENTUM, "K_min": K_MIN, "leakage": LEAKAGE}

    def exit_initialization(self) -> None:
        n = int(self.n_nodes)
        s = controller_state(self, NODES + 4 * n)
        z = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
        s[N_NODES] = n
        s[INV2B2] = 1.0 / (2.0 * self.width * self.width)
        s[INV_SE] = 1.0 / self.scale_e
        s[INV_SD] = 1.0 / self.scale_edot
        s[SCALE_TAU], s[SCALE_E], s[SCALE_EDOT] = self.scale_tau, self.scale_e, self.scale_edot
        for name in ("bias", "eta", "momentum", "K_min", "leakage"):
            s[self.LIVE[name]] = getattr(self, name)
        s[NODES:NODES + n] = z
        s[NODES + n:NODES + 2 * n] = z
        s[NODES + 2 * n:] = float(self.w0)
        self._install(s)
        self._outputs[:] = 0.0
        self._outputs[K] = max(self.K_min, self.bias)

    def weights(self) -> np.ndarray:
        """The network's weights W (a copy)."""
        n = int(self._state[N_NODES])
        return self._state[NODES + 2 * n:NODES + 3 * n].copy()
