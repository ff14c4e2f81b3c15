"""Acceleration of the coupling iteration x -> G(x) of a loop (cosim.master.coupling).

x holds a loop's coupled inputs as the master set them for one try of the macro step, G(x) the values the
connections deliver after that try, r = G(x) - x the residual. Every method works on x scaled by each input's
scale (so that a force in newtons and a velocity in m/s weigh alike) and proposes the next x:

- "none": plain fixed point, x+ = G(x). Converges only where the loop contracts (|dG/dx| < 1), slowly near 1.
- "aitken": Aitken's dynamic relaxation, x+ = x + w r with w updated from the last two residuals,
  w_k = -w_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2 (Irons & Tuck 1969; U. Kuettler, W. A. Wall,
  "Fixed-point fluid-structure interaction solvers with dynamic relaxation", Comput. Mech. 43 (2008) 61-72).
  The first w of a step is the last w of the step before (Kuettler & Wall), limited to |w| <= OMEGA_MAX.
- "iqn-ils": interface quasi-Newton with an inverse Jacobian from a least-squares model (J. Degroote,
  K.-J. Bathe, J. Vierendeels, "Performance of a new partitioned procedure versus a monolithic procedure in
  fluid-structure interaction", Comput. Struct. 87 (2009) 793-801). The columns of V are differences of
  residuals, those of W differences of G between iterations; c solves min |V c + r_k| and
  x+ = x_k + r_k + W c. On a linear loop it is exact after as many iterations as the loop has independent
  inputs (plus one), whether plain iteration converges or not. Columns of the last `reuse` steps are kept
  (IQN-ILS(q) in Degroote et al.); the first iteration of a step without them relaxes with OMEGA_START.
"""
from __future__ import annotations

import math

import numpy as np

OMEGA_START = 0.5    # the first relaxation of a run (Aitken) or of a step without a model (IQN-ILS)
OMEGA_MAX = 10.0
REUSE = 2            # IQN-ILS: columns of the last 2 steps (fewest iterations on the plant pair of docs/model.md)


class FixedPoint:
    """x+ = G(x)."""

    def start(self, scale: np.ndarray) -> None:
        """A new macro step: `scale` (positive) divides every input."""

    def next(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        return g.copy()

    def accept(self) -> None:
        """The macro step converged (or was accepted): what the method learnt may serve the next one."""


class Aitken(FixedPoint):
    def __init__(self) -> None:
        self.omega = OMEGA_START
        self.r_prev: np.ndarray | None = None

    def start(self, scale: np.ndarray) -> None:
        self.scale = scale
        self.r_prev = None
        w = self.omega
        self.omega = OMEGA_START if not math.isfinite(w) or w == 0.0 else max(-OMEGA_MAX, min(OMEGA_MAX, w))

    def next(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        r = (g - x) / self.scale
        if self.r_prev is not None:
            dr = r - self.r_prev
            denom = float(dr @ dr)
            if denom > 0.0:
                self.omega = -self.omega * float(self.r_prev @ dr) / denom
        self.r_prev = r
        return x + self.omega * (g - x)


class IQNILS(FixedPoint):
    def __init__(self, reuse: int = REUSE) -> None:
        self.reuse = reuse
        self.old: list[tuple[np.ndarray, np.ndarray]] = []   # (V, W) of the last `reuse` steps, newest first

    def start(self, scale: np.ndarray) -> None:
        self.scale = scale
        self.r_prev: np.ndarray | None = None
        self.g_prev: np.ndarray | None = None
        self.dr: list[np.ndarray] = []
        self.dg: list[np.ndarray] = []

    def next(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        r = g - x
        if self.r_prev is not None:
            self.dr.insert(0, r - self.r_prev)
            self.dg.insert(0, g - self.g_prev)
        self.r_prev, self.g_prev = r, g
        V, W = self._model()
        if V is None:
            return x + OMEGA_START * r
        s = self.scale
        c = np.linalg.lstsq(V / s[:, None], -r / s, rcond=1e-12)[0]
        return x + r + W @ c

    def _model(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """V and W in the inputs' own units (scaled for the least squares), this step's columns first."""
        vs = [np.column_stack(self.dr)] if self.dr else []
        ws = [np.column_stack(self.dg)] if self.dg else []
        vs += [v for v, _ in self.old]
        ws += [w for _, w in self.old]
        if not vs:
            return None, None
        return np.hstack(vs), np.hstack(ws)

    def accept(self) -> None:
        if self.reuse and self.dr:
            self.old.insert(0, (np.column_stack(self.dr), np.column_stack(self.dg)))
            del self.old[self.reuse:]


def acceleration(name: str) -> FixedPoint:
    """The method of [experiment.coupling] acceleration."""
    return {"none": FixedPoint, "aitken": Aitken, "iqn-ils": IQNILS}[name]()
