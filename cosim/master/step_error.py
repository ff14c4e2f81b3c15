"""The error estimates of step-size control (cosim/master/step_control.py): how wrong the coupling of the step just
taken was, as the ratio of the step taken to the largest one the tolerance allows (accepted when <= 1).

- CouplingError (method "error"): every continuous coupling signal y (a Float output into another component
  that follows the variable step). A held input is wrong by up to the change of its source over the step,
  e = |y(t + h) - y(t)|, O(h): q = 1; an input with input_approximation = "linear" by the difference between
  the value obtained and the value extrapolated from the previous step, e = |y(t + h) - y(t) - h s|, O(h^2):
  q = 2. In a mixed absolute/relative norm, err = max_i (e_i / (tolerance * (1 + peak_i)))^(1/q_i), peak_i the
  largest |y_i| seen so far.
- EnergyResidual (method "energy"): power bonds as in ECCO (Sadjina et al. 2017, "Energy conservation and power
  bonds in co-simulations", and libcosim's ecco_algorithm). A bond ("a.F", "b.v") couples a.F -> b's input
  F_in and b.v -> a's input v_in; after the step the power leaving a is P_a = F * v_in, the power entering b is
  P_b = F_in * v, and the energy residual of the bond over the step is dE = h (P_a - P_b). With
  E = h max(|P_a|, |P_b|), eps = sqrt(mean over bonds of (|dE| / (tolerance * (1 + |E|)))^2), O(h^2): q = 2,
  err = eps^(1/2).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.variables import TYPES
from cosim.master.plan import LinearMove, StepPlan


def _move(plan: StepPlan, conn: Any) -> tuple[Any, Any]:
    """The writer buffer of `conn`'s destination and the move that fills it (gain * source + offset)."""
    for c in plan.components:
        for w in c.writes:
            for m in w.moves:
                if m.connection is conn:
                    return w.buffer, m
    raise AssertionError(f"no move for {conn}")   # every connection has one (FixedStepAlgorithm builds them)


class CouplingError:
    """Method "error"; `followers` are the components that take the variable step (no fixed sample time)."""

    def __init__(self, system: Any, plan: StepPlan, followers: set[str], tolerance: float) -> None:
        self.tolerance = tolerance
        self.signals: list[tuple[Any, int, bool]] = []    # (buffer, index, linear) of each coupling's source
        for conn in system.connections:
            var = system.component(conn.src).variable(conn.src_var)
            if conn.src not in followers or conn.dst not in followers or TYPES[var.type].kind != "float" \
                    or var.variability != "continuous":
                continue
            buf, j = plan.slots[(conn.src, conn.src_var)]
            linear = isinstance(_move(plan, conn)[1], LinearMove)
            if all(s[0] is not buf or s[1] != j or s[2] != linear for s in self.signals):
                self.signals.append((buf, j, linear))
        n = len(self.signals)
        self.y0, self.yprev, self.peak = [0.0] * n, [0.0] * n, [0.0] * n

    def start(self) -> None:
        """Before a step: the values at its start."""
        y0 = self.y0
        for i, (buf, j, _) in enumerate(self.signals):
            y0[i] = buf[j]

    def estimate(self, h: float, h_prev: float) -> float:
        tol, err, r = self.tolerance, 0.0, h / h_prev
        for (buf, j, linear), y0, yp, peak in zip(self.signals, self.y0, self.yprev, self.peak):
            if linear:
                e = math.sqrt(abs(buf[j] - y0 - r * (y0 - yp)) / (tol * (1.0 + peak)))
            else:
                e = abs(buf[j] - y0) / (tol * (1.0 + peak))
            if e > err:
                err = e
        return err

    def accepted(self) -> None:
        """After an accepted step (or at the start): the slopes' history and the peaks."""
        peak, yprev = self.peak, self.yprev
        for i, (buf, j, _) in enumerate(self.signals):
            yprev[i] = self.y0[i]
            a = abs(buf[j])
            if a > peak[i]:
                peak[i] = a


class EnergyResidual:
    """Method "energy" on the bonds [("a.F", "b.v"), ...]; a bond that is not a pair of connected outputs is a
    ConfigError naming it."""

    def __init__(self, system: Any, plan: StepPlan, bonds: Sequence[tuple[str, str]], tolerance: float) -> None:
        self.tolerance = tolerance
        self.bonds = [self._bond(system, plan, b) for b in bonds]

    @staticmethod
    def _bond(system: Any, plan: StepPlan, bond: tuple[str, str]) -> tuple[Any, ...]:
        """F out, v in of a, F in of b, v out, each input with its connection's gain and offset (the residual
        compares the source quantities)."""
        where = f"[experiment.step_control] bonds [{bond[0]!r}, {bond[1]!r}]"
        (a, f), (b, v) = (s.split(".", 1) for s in bond)
        for comp, var in ((a, f), (b, v)):
            if comp not in system.members:
                raise ConfigError(f"{where}: no component {comp!r}")
            if system.component(comp).variable(var).causality != "output":
                raise ConfigError(f"{where}: {comp}.{var} is not an output")
        f_to_b = [c for c in system.connections if (c.src, c.src_var, c.dst) == (a, f, b)]
        v_to_a = [c for c in system.connections if (c.src, c.src_var, c.dst) == (b, v, a)]
        if not f_to_b or not v_to_a:
            missing = f"{a}.{f} -> {b}.<input>" if not f_to_b else f"{b}.{v} -> {a}.<input>"
            raise ConfigError(f"{where}: a power bond needs both connections {a}.{f} -> {b} and {b}.{v} -> {a}; "
                              f"there is no {missing}")
        v_in, f_in = v_to_a[0], f_to_b[0]
        if v_in.gain == 0.0 or f_in.gain == 0.0:
            raise ConfigError(f"{where}: a bond's connections need a nonzero gain")
        (vib, vim), (fib, fim) = _move(plan, v_in), _move(plan, f_in)
        return (*plan.slots[(a, f)], vib, vim.dst_index, v_in.gain, v_in.offset,
                fib, fim.dst_index, f_in.gain, f_in.offset, *plan.slots[(b, v)])

    def start(self) -> None:
        pass

    def estimate(self, h: float, h_prev: float) -> float:
        tol, total = self.tolerance, 0.0
        for fb, fj, vib, vij, vg, vo, fib, fij, fg, fo, vb, vj in self.bonds:
            p_a, p_b = fb[fj] * (vib[vij] - vo) / vg, (fib[fij] - fo) / fg * vb[vj]
            level = h * max(abs(p_a), abs(p_b))
            total += (h * abs(p_a - p_b) / (tol * (1.0 + level))) ** 2
        return math.sqrt(math.sqrt(total / len(self.bonds)))

    def accepted(self) -> None:
        pass
