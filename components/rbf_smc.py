"""RBF-network sliding mode controller (paper Section 3.2, Eqs 26-32, corrected).

The switching gain K of Eq 25 is replaced by the output of a Gaussian RBF network on x = [e, e_dot]
(the same e, e_dot and s as the SMC, components.smc; the control law is the SMC's, Eq 29 = Eq 25 with K-hat):

    z       = [e / scale_e, e_dot / scale_edot]                      (inputs scaled to the centres' range)
    h_j     = exp(-||z - c_j||^2 / (2 b^2))                           (Eq 26 with the minus sign restored;
                                                                       width convention: 2 b_j^2, all b_j = b)
    K-hat   = max(K_min, W^T h + bias)                                (Eq 27; `bias` is the paper's alpha)

The centres c_j lie on the diagonal of the scaled input square, c_j = (z_j, z_j) with z_j evenly spaced on
[-1, 1] (n_nodes of them; n_nodes = 1 puts the centre at the origin). K-hat is clipped at K_min >= 0 because a
negative switching gain would turn the sliding condition around.

Weight update, Eqs 28-32 corrected. Loss E = e^2/2 (Eq 28). Chain rule (Eq 31):

    dE/dW = e * dF_L/du * du/dK * dK/dW
    dF_L/du ~ o5 = n1 k_s / tau         (the paper's item 1; strictly it is d(F_L'')/du, a sensitivity proxy)
    du/dK   = -sw(s) / o5               (from Eq 29; the paper prints 1/o4, Eq 29 has 1/o5)
    dK/dW   = h                         (for K = W^T h + bias; the printed factor sgn(W^T h) would belong to
                                         |W^T h|, not to Eq 27)

so dE/dW = -e sw(s) h: o5 cancels. With the learning rate eta and the momentum factor `momentum` (called
alpha in Eq 32, a name the paper already uses for the bias), Eq 32 with the new weight on the left:

    W(k+1) = W(k) + eta e sw(s) h + momentum (W(k) - W(k-1))  [- leakage h_step W(k)]

Units: K is in N/s^2 and e in N, so eta is in 1/s^2 per step. The paper gives eta in [0, 1]; in SI units that
moves K (of order 1e5-1e7 here) by less than one unit per step, i.e. not at all, so eta is a free parameter
here (tuned by the report's study). sw(s) is sgn(s), or sat(s/boundary_layer).

Two options that are not in the paper (both off by default, which keeps the paper's numbers):

* input scaling to the case's error range, `scale_tau` > 0 [s]: the scales follow twice the exponentially
  weighted RMS of e and e_dot over about scale_tau (m <- m + (h/scale_tau) (x^2 - m), scale = max(floor,
  2 sqrt(m))), never below scale_e and scale_edot. With fixed scales of +/-5 N the centres only see errors of a
  few newtons: under a 20 % flow-gain error (errors of 100 N) every node is far from the input and the gain never
  moves; the running scale puts the centres where the errors are, whatever the case.
* leakage (sigma-modification), `leakage` = sigma [1/s]: W(k+1) = ... - sigma h W(k), the standard remedy for
  the unbounded drift of a gradient law whose error never reaches zero (noise, quantisation, model error):
  W stays bounded by about eta |e| / (sigma h) instead of growing like the integral of |e|.

The distances to the nodes and the weight update are vectorised numpy passes; the exp of Eq 26 and the sum of
Eq 27 run over the node list with the C library's exp, summed in node order. numpy's AVX-512 exp and OpenBLAS's dot
differ from these in the last bit: with them a run's bytes would depend on the CPU, and the compiled controller
(components.compiled.rbf_smc) would not reproduce this one.
"""
from __future__ import annotations

from math import copysign, exp, sqrt

import numpy as np

from .smc import SlidingModeController


Z_FAR = 1e150   # a scaled input beyond it is held there (its square stays finite)


class RBFSlidingModeController(SlidingModeController):
    """SMC whose switching gain is the output of an online-trained Gaussian RBF network."""

    compiled_variant = "components.compiled.rbf_smc:RBFSlidingModeControllerCompiled"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("n_nodes", "parameter", 5, description="number of Gaussian nodes")
        d("scale_e", "parameter", 5.0, unit="N", description="e that maps to the outermost centre")
        d("scale_edot", "parameter", 500.0, unit="N/s", description="e_dot that maps to the outermost centre")
        d("width", "parameter", 1.0, unit="1", description="node width b (scaled units), h = exp(-d^2/(2 b^2))")
        d("bias", "parameter", 1.0e6, unit="N/s2", description="bias of the network output (paper's alpha)")
        d("w0", "parameter", 0.0, unit="N/s2", description="initial value of every weight")
        d("eta", "parameter", 1.0e3, unit="1/s2", description="learning rate")
        d("momentum", "parameter", 0.05, unit="1", description="momentum factor of Eq 32")
        d("K_min", "parameter", 0.0, unit="N/s2", description="lower bound of the switching gain")
        d("scale_tau", "parameter", 0.0, unit="s",
          description="0: fixed input scales; > 0: scales follow 2 x the running RMS of e, e_dot over this time")
        d("leakage", "parameter", 0.0, unit="1/s", description="sigma-modification of the weight update (0: off)")

    def _declare_gain(self) -> None:
        # K is the network output here, not a parameter
        self.declare("K", "output", 0.0, unit="N/s2", description="switching gain K-hat used in this step")

    def exit_initialization(self) -> None:
        super().exit_initialization()
        n = int(self.n_nodes)
        z = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
        self._ce = z.copy()
        self._cd = z.copy()
        self.W = np.full(n, float(self.w0))
        self._W_prev = self.W.copy()
        self._inv2b2 = 1.0 / (2.0 * self.width * self.width)
        self._inv_se = 1.0 / self.scale_e
        self._inv_sd = 1.0 / self.scale_edot
        self._ms_e = self._ms_d = 0.0
        self._h = np.empty(n)
        self._tmp = np.empty(n)
        self._tmp2 = np.empty(n)
        self.K = max(self.K_min, self.bias)

    def features(self, e: float, e_dot: float) -> np.ndarray:
        """h(x) of Eq 26 (written into an internal buffer and returned)."""
        h, t2 = self._h, self._tmp2
        ze, zd = e * self._inv_se, e_dot * self._inv_sd
        # Far outside the centres every h_j is 0: held at +/-Z_FAR the squares stay finite, the result is the same
        # (the compiled controller's inf squares give exp(-inf) = 0 too) and numpy warns of no overflow.
        ze = ze if -Z_FAR < ze < Z_FAR else copysign(Z_FAR, ze)
        zd = zd if -Z_FAR < zd < Z_FAR else copysign(Z_FAR, zd)
        np.subtract(self._ce, ze, out=h)
        np.multiply(h, h, out=h)
        np.subtract(self._cd, zd, out=t2)
        np.multiply(t2, t2, out=t2)
        np.add(h, t2, out=h)
        np.multiply(h, -self._inv2b2, out=h)
        for j, x in enumerate(h.tolist()):
            h[j] = exp(x)
        return h

    def gain(self, h: np.ndarray) -> float:
        """K-hat of Eq 27, clipped at K_min."""
        acc = 0.0
        for w, hj in zip(self.W.tolist(), h.tolist()):
            acc += w * hj
        k = acc + self.bias
        return k if k > self.K_min else self.K_min

    def loss_gradient(self, e: float, sw: float, h: np.ndarray) -> np.ndarray:
        """dE/dW of Eq 31 (corrected): e * o5 * (-sw/o5) * h."""
        return e * self._o5 * (-sw * self._inv_o5) * h

    def rescale(self, e: float, e_dot: float, h_step: float) -> None:
        """Input scales from the running mean squares of e and e_dot (scale_tau > 0)."""
        a = h_step / self.scale_tau
        self._ms_e += a * (e * e - self._ms_e)
        self._ms_d += a * (e_dot * e_dot - self._ms_d)
        se = 2.0 * sqrt(self._ms_e)
        sd = 2.0 * sqrt(self._ms_d)
        self._inv_se = 1.0 / (se if se > self.scale_e else self.scale_e)
        self._inv_sd = 1.0 / (sd if sd > self.scale_edot else self.scale_edot)

    def do_step(self, t: float, h_step: float) -> None:
        e, e_dot, s = self.surface()
        self.e = e
        self.e_dot = e_dot
        self.s = s
        if self.scale_tau > 0.0:
            self.rescale(e, e_dot, h_step)
        h = self.features(e, e_dot)
        K = self.gain(h)
        sw = self.switch(s)
        self.K = K
        self._apply(self._control(K, sw))
        # Eq 32: W(k+1) = W(k) - eta dE/dW + momentum (W(k) - W(k-1)); dE/dW = -e sw h
        W, Wp, tmp = self.W, self._W_prev, self._tmp
        np.subtract(W, Wp, out=tmp)
        Wp[:] = W
        np.multiply(tmp, self.momentum, out=tmp)
        W += tmp
        if sw != 0.0 and e != 0.0:
            np.multiply(h, self.eta * e * sw, out=tmp)
            W += tmp
        if self.leakage > 0.0:                          # sigma-modification on W(k), now in Wp
            np.multiply(Wp, self.leakage * h_step, out=tmp)
            W -= tmp
