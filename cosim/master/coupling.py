"""Iterative coupling: the components on a loop repeat each macro step until their coupled inputs agree.

A plain macro step is explicit: inside a loop (components that feed each other, the strongly connected
components of System.stepping_order) somebody steps with an input from the start of the step, so the loop lags.
With [experiment.coupling] iterate = true, each loop takes its macro step as a fixed-point iteration:

    save a Checkpoint of the loop's components (states and plan buffers)
    x = the values the loop's connections would write now (+ the change of the converged x over the last step)
    repeat:  step the loop with its coupled inputs set to x (Gauss-Seidel or Jacobi order)
             G = the values the connections would write after that try, r = G - x
             converged if every |r_j| <= tolerance * scale_j:   keep the try
             else restore the checkpoint and x = acceleration(x, G)   (cosim.master.acceleration)

The iterated inputs ("torn" inputs) are, with Jacobi, every Real connection inside the loop; with Gauss-Seidel
those whose source steps later in the loop (or is the component itself): a connection from a component that
stepped before in the same try carries that try's fresh value. scale_j is the largest magnitude the input has
taken in the run so far (or its current value, if larger). Integer and Boolean connections inside a loop are
moved as in the plain step. Components outside loops step once, in the plain algorithm's order, with the loop's
converged outputs (Gauss-Seidel) or the values at the start of the step (Jacobi).

The master sets the torn inputs itself, through the loop's slice of the plan's ops (in the algorithm's order)
with copies of the moves: a torn move reads the iterate x, a move from outside the loop the values taken before
the step. A torn input is one whose source's fetch does not run before it in the slice (Jacobi: every one;
Gauss-Seidel: those from the component itself or from one later in the loop). The slices run through compile_step
(interpreted_step with --debug): neither step changes. A torn linear input (input_approximation = "linear")
interpolates from its value at the start of the step to x over the step, so the converged step interpolates
between consistent values.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from cosim.core.coupling_settings import Coupling
from cosim.core.errors import ComponentError
from cosim.core.variables import TYPES
from cosim.master.acceleration import acceleration
from cosim.master.algorithm import FixedStepAlgorithm
from cosim.master.checkpoint import Checkpoint, refuse_without_state
from cosim.master.compiled_step import compile_step
from cosim.master.failures import StepFailures
from cosim.master.plan import ComponentPlan, Fetch, LinearMove, Move, Op, StepPlan
from cosim.master.step import StepFunction, interpreted_step

WHY = "iterative coupling ([experiment.coupling] iterate = true)"


def sub_step(plan: StepPlan, ops: list[Op], failures: StepFailures, debug: bool) -> StepFunction:
    """step(k) of a slice of the plan's ops (or of copies of them), compiled or (debug) interpreted."""
    sub = StepPlan(t0=plan.t0, h=plan.h, components=plan.components, ops=ops, slots={})
    return interpreted_step(sub, failures) if debug else compile_step(sub, failures)


@dataclass(slots=True)
class _Torn:
    move: Move          # the plan's move: its source (and conversion) give G
    dst: int            # position of the component it feeds in the loop
    src: int            # position of its source in the loop
    label: str          # "a.y -> b.u", for messages


class Loop:
    """One strongly connected set of components, iterated within each macro step."""

    def __init__(self, plan: StepPlan, members: list[ComponentPlan], coupling: Coupling,
                 failures: StepFailures, debug: bool) -> None:
        self.members = members
        self.names = [c.name for c in members]
        self.label = " -> ".join(self.names + [self.names[0]])
        self.coupling = coupling
        self.terminations = failures.terminations
        pos = {n: i for i, n in enumerate(self.names)}
        self.torn: list[_Torn] = []
        self.x: list[float] = []          # the iterate: what the torn moves write
        self.outer: list[Any] = []        # the values of the sources outside the loop, taken before the step
        self.outer_moves: list[Move] = []
        self._outer_index: dict[int, int] = {}
        self.components = plan.components
        ops = [op for op in plan.ops if plan.components[op.comp].name in pos]
        self.try_step = sub_step(plan, self._copy(ops, pos, True), failures, debug)
        self.plain_step = sub_step(plan, self._copy(ops, pos, False), failures, debug)
        self.checkpoint = Checkpoint(plan, self.names)
        self.peak = [0.0] * len(self.torn)
        self.method = acceleration(coupling.acceleration)
        self.periodic = all(c.multiplier == 1 for c in members)
        self.last: list[float] | None = None     # the converged x of the last step and of the one before
        self.before: list[float] | None = None
        self.steps = self.iterations = self.most = 0
        self.failed = 0
        self.worst: tuple[float, float] = (0.0, 0.0)    # (relative residual, time) of the worst failed step

    def _copy(self, ops: list[Op], pos: dict[str, int], tear: bool) -> list[Op]:
        """The loop's ops with its moves from outside the loop reading `outer` and, if `tear`, its torn moves
        (whose source's fetch has not run before them) reading x."""
        out: list[Op] = []
        fetched: set[int] = set()
        for op in ops:
            if isinstance(op, Fetch):
                fetched.add(id(op.read.buffer))
            if isinstance(op, Move):
                op = self._retarget(op, pos, tear and id(op.src) not in fetched)
            out.append(op)
        return out

    def _retarget(self, m: Move, pos: dict[str, int], tear: bool) -> Move:
        conn, c = m.connection, self.components[m.comp]
        if conn.src not in pos:
            if id(m) not in self._outer_index:
                self._outer_index[id(m)] = len(self.outer)
                self.outer.append(m.src[m.src_index])
                self.outer_moves.append(m)
            return replace(m, src=self.outer, src_index=self._outer_index[id(m)])
        if not tear or TYPES[c.component.variable(conn.dst_var).type].kind != "float":
            return m
        j = len(self.torn)
        self.torn.append(_Torn(m, pos[c.name], pos[conn.src], str(conn)))
        self.x.append(0.0)
        if isinstance(m, LinearMove):   # interpolate from the value at t to x
            return replace(m, src=self.x, src_index=j, converts=False, source_ahead=True)
        return replace(m, src=self.x, src_index=j, converts=False)

    def take_outer(self, k: int = 0, t: float = 0.0) -> None:
        """The values of the loop's sources outside it, as the plain step would read them now."""
        outer = self.outer
        for j, m in enumerate(self.outer_moves):
            outer[j] = m.src[m.src_index]

    def _delivered(self) -> list[float]:
        """G: what each torn connection would write now."""
        out = []
        for tm in self.torn:
            m = tm.move
            v = m.src[m.src_index]
            out.append(v * m.gain + m.offset if m.converts else v)
        return out

    def step(self, k: int, t: float) -> None:
        """The loop's macro step from t (base step k), iterated to the tolerance (take_outer() before)."""
        active = None
        if not self.periodic:
            due = {i for i, c in enumerate(self.members) if k % c.multiplier == 0}
            active = [tm.dst in due and tm.src in due for tm in self.torn]
            if not any(active):     # no torn input changes within this step: nothing to iterate
                self.plain_step(k)
                return
        cp, x, tol, peak = self.checkpoint, self.x, self.coupling.tolerance, self.peak
        cp.save()
        g = self._delivered()
        if self.last is None:
            x[:] = g
        else:                       # extrapolated from the last two steps
            x[:] = [gj + a - b for gj, a, b in zip(g, self.last, self.before)]
        self.method.start(np.array([max(p, abs(v)) or 1.0 for p, v in zip(peak, g)]))
        n, ended = self.coupling.max_iterations, len(self.terminations)
        for it in range(1, n + 1):
            self.try_step(k)
            g = self._delivered()
            worst, where = 0.0, 0
            for j, (xj, gj) in enumerate(zip(x, g)):
                bound = tol * max(peak[j], abs(xj), abs(gj))
                excess = abs(gj - xj) / bound if bound > 0.0 else (0.0 if gj == xj else math.inf)
                if excess > worst and (active is None or active[j]):
                    worst, where = excess, j
            if worst <= 1.0:
                self.method.accept()
                break
            if it == n:
                self._not_converged(t, worst * tol, where, abs(g[where] - x[where]), it)
                break
            cp.restore()
            del self.terminations[ended:]   # a request to end the run from a rejected try is rolled back too
            x[:] = self.method.next(np.array(x), np.array(g)).tolist()
        for j, xj in enumerate(x):
            if abs(xj) > peak[j]:
                peak[j] = abs(xj)
        if self.periodic:
            self.before, self.last = (x[:] if self.last is None else self.last), x[:]
        self.steps += 1
        self.iterations += it
        self.most = max(self.most, it)

    def _not_converged(self, t: float, rel: float, j: int, residual: float, iterations: int) -> None:
        if self.coupling.on_nonconvergence == "warn":
            self.failed += 1
            if rel > self.worst[0]:
                self.worst = (rel, t)
            return
        raise ComponentError(
            f"iterative coupling of the loop {self.label} did not converge at t = {t:.6g} s: after {iterations} "
            f"iterations the residual of {self.torn[j].label} is {residual:.3g} ({rel:.3g} relative to its scale, "
            f"tolerance {self.coupling.tolerance:g}); raise max_iterations, loosen the tolerance, try "
            "acceleration = 'iqn-ils' or a shorter step, or set on_nonconvergence = 'warn' to go on",
            component=self.names[self.torn[j].dst], time=t)

    def notes(self) -> list[str]:
        c = self.coupling
        out = []
        if self.steps:
            out.append(f"iterative coupling, loop {self.label}: {self.iterations / self.steps:.3g} iterations per "
                       f"step on average, at most {self.most} (acceleration {c.acceleration!r})")
        if self.failed:
            out.append(f"iterative coupling, loop {self.label}: {self.failed} of {self.steps} steps did not converge "
                       f"in {c.max_iterations} iterations (largest relative residual {self.worst[0]:.3g} at "
                       f"t = {self.worst[1]:.6g} s, tolerance {c.tolerance:g}); each kept its last try")
        return out


class IteratedStep:
    """step(k) with the loops iterated; the other components' ops run once as in the plain algorithm.

    The plan's ops are cut into blocks, in order: each loop takes the values of its outer sources where its first
    op is and runs its iterated step where its last op is; the other ops between run as plain sub-steps."""

    def __init__(self, plan: StepPlan, failures: StepFailures, loops: list[Loop], debug: bool) -> None:
        self.plan = plan
        self.loops = loops
        loop_of = {c.index: lp for lp in loops for c in lp.members}
        first = {id(lp): min(i for i, op in enumerate(plan.ops) if loop_of.get(op.comp) is lp) for lp in loops}
        last = {id(lp): max(i for i, op in enumerate(plan.ops) if loop_of.get(op.comp) is lp) for lp in loops}
        self.blocks: list[Callable[[int, float], None]] = []
        run: list[Op] = []
        for i, op in enumerate(plan.ops):
            lp = loop_of.get(op.comp)
            if lp is None:
                run.append(op)
                continue
            if i in (first[id(lp)], last[id(lp)]) and run:
                self.blocks.append(_plain(sub_step(plan, run, failures, debug)))
                run = []
            if i == first[id(lp)]:
                self.blocks.append(lp.take_outer)
            if i == last[id(lp)]:
                self.blocks.append(lp.step)
        if run:
            self.blocks.append(_plain(sub_step(plan, run, failures, debug)))
        self.finished = False

    def __call__(self, k: int) -> None:
        t = self.plan.t0 + k * self.plan.h
        for block in self.blocks:
            block(k, t)

    def finish(self) -> list[str]:
        """Free the loops' saved states; the notes on iterations and non-convergence (once)."""
        if self.finished:
            return []
        self.finished = True
        notes = []
        for lp in self.loops:
            try:
                lp.checkpoint.free()
            except Exception:   # after a failure the FMU may refuse; the run's own error is what counts
                pass
            notes += lp.notes()
        return notes


def _plain(step: StepFunction) -> Callable[[int, float], None]:
    return lambda k, t: step(k)


def iterated_step(plan: StepPlan, failures: StepFailures, cycles: list[list[str]],
                  coupling: Coupling, notes: list[str], debug: bool = False) -> IteratedStep | None:
    """The iterated step of `plan`, or None (with a note) when no loop has a Real input to iterate.

    Refuses (ConfigError) when a component on a loop cannot save and restore its state."""
    if not cycles:
        notes.append("experiment.coupling: the system has no loop (no components that feed each other): nothing "
                     "to iterate, every component steps once as without iterate")
        return None
    refuse_without_state(plan, [n for cyc in cycles for n in cyc], WHY)
    loops = []
    for cyc in cycles:
        lp = Loop(plan, [c for c in plan.components if c.name in cyc], coupling, failures, debug)
        if lp.torn:
            loops.append(lp)
        else:
            notes.append(f"experiment.coupling: the loop {lp.label} has no Real connection to iterate; it steps "
                         "once as without iterate")
    if not loops:
        return None
    return IteratedStep(plan, failures, loops, debug)


class IteratedAlgorithm(FixedStepAlgorithm):
    """The fixed-step algorithm with each loop's macro step iterated to the tolerance ([experiment.coupling]
    iterate = true); without a loop to iterate it steps as the plain one, with a note."""

    iterated: IteratedStep | None = None

    def prepare(self, debug: bool = False) -> None:
        super().prepare(debug)
        self.iterated = iterated_step(self.step_plan, self.failures, self.cycles, self.experiment.coupling,
                                      self.notes, debug)
        if self.iterated is not None:
            self.step = self.iterated
            self.python_only = "[experiment.coupling] iterate"

    def finish(self) -> None:
        super().finish()
        if self.iterated is not None:
            self.notes += self.iterated.finish()
