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

The master sets the torn inputs itself, through copies of the loop's ComponentPlans whose torn moves read
the iterate x; the copies run through the interpreted step's helpers (step.py), so neither the compiled nor
the interpreted step changes. A torn linear input (input_approximation = "linear") interpolates from its value
at the start of the step to x over the step, so the converged step interpolates between consistent values.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cosim.core.coupling_settings import Coupling
from cosim.core.errors import ComponentError
from cosim.core.system import System
from cosim.core.variables import TYPES
from cosim.master.acceleration import acceleration
from cosim.master.checkpoint import Checkpoint, refuse_without_state
from cosim.master.failures import StepFailures
from cosim.master.plan import ComponentPlan, LinearMove, Move, StepPlan, Write
from cosim.master.step import do_step, fetch, transfer

WHY = "iterative coupling ([experiment.coupling] iterate = true)"


def _guarded(failures: StepFailures, action: Callable[..., None], c: ComponentPlan, *args: object) -> None:
    try:
        action(c, *args)
    except BaseException as exc:   # StepFailures.fail re-raises what is not a component failure
        failures.fail(c.index, exc)


def _run(cs: Sequence[ComponentPlan], t: float, gauss_seidel: bool, failures: StepFailures) -> None:
    """One try of the macro step of the components cs, in the plain algorithm's order."""
    if gauss_seidel:
        for c in cs:
            _guarded(failures, transfer, c)
            _guarded(failures, do_step, c, t)
            _guarded(failures, fetch, c, failures)
    else:
        for c in cs:
            _guarded(failures, transfer, c)
        for c in cs:
            _guarded(failures, do_step, c, t)
        for c in cs:
            _guarded(failures, fetch, c, failures)


@dataclass(slots=True)
class _Torn:
    move: Move          # the plan's move: its source (and conversion) give G
    dst: int            # position of the component it feeds in the loop
    src: int            # position of its source in the loop
    label: str          # "a.y -> b.u", for messages


def _connections(system: System, c: ComponentPlan) -> list[list]:
    """The connections behind c's writes and moves, grouped as FixedStepAlgorithm._writes groups them."""
    by_type: dict[str, list] = {}
    for conn in system.inputs_of(c.name):
        by_type.setdefault(c.component.variable(conn.dst_var).type, []).append(conn)
    return list(by_type.values())


class Loop:
    """One strongly connected set of components, iterated within each macro step."""

    def __init__(self, plan: StepPlan, members: list[ComponentPlan], system: System, coupling: Coupling,
                 failures: StepFailures) -> None:
        self.members = members
        self.names = [c.name for c in members]
        self.label = " -> ".join(self.names + [self.names[0]])
        self.gauss_seidel = plan.gauss_seidel
        self.coupling = coupling
        self.failures = failures
        pos = {n: i for i, n in enumerate(self.names)}
        self.torn: list[_Torn] = []
        self.x: list[float] = []          # the iterate: what the torn moves write
        self.stepped = [self._copy(c, pos, system) for c in members]
        self.checkpoint = Checkpoint(plan, self.names)
        self.peak = np.zeros(len(self.torn))
        self.method = acceleration(coupling.acceleration)
        self.periodic = all(c.multiplier == 1 for c in members)
        self.last: np.ndarray | None = None     # the converged x of the last step and of the one before
        self.before: np.ndarray | None = None
        self.steps = self.iterations = self.most = 0
        self.failed = 0
        self.worst: tuple[float, float] = (0.0, 0.0)    # (relative residual, time) of the worst failed step

    def _copy(self, c: ComponentPlan, pos: dict[str, int], system: System) -> ComponentPlan:
        """c with its torn moves reading the iterate x instead of their source."""
        writes = []
        for w, conns in zip(c.writes, _connections(system, c)):
            moves = []
            for m, conn in zip(w.moves, conns):
                real = TYPES[c.component.variable(conn.dst_var).type].kind == "float"
                torn = conn.src in pos and real and (not self.gauss_seidel or pos[conn.src] >= pos[c.name])
                if not torn:
                    moves.append(m)
                    continue
                j = len(self.torn)
                self.torn.append(_Torn(m, pos[c.name], pos[conn.src], str(conn)))
                self.x.append(0.0)
                if isinstance(m, LinearMove):
                    moves.append(LinearMove(src=self.x, src_index=j, dst_index=m.dst_index, previous=m.previous,
                                            derivative=m.derivative, inv_h=m.inv_h, source_ahead=True))
                else:
                    moves.append(Move(src=self.x, src_index=j, dst_index=m.dst_index))
            writes.append(Write(buffer=w.buffer, flush=w.flush, moves=moves, derivative_flush=w.derivative_flush))
        return ComponentPlan(index=c.index, name=c.name, component=c.component, multiplier=c.multiplier, h=c.h,
                             writes=writes, step=c.step, reads=c.reads)

    def _delivered(self) -> np.ndarray:
        """G: what each torn connection would write now."""
        out = np.empty(len(self.torn))
        for j, tm in enumerate(self.torn):
            m = tm.move
            v = m.src[m.src_index]
            out[j] = v * m.gain + m.offset if m.converts else v
        return out

    def step(self, k: int, t: float) -> None:
        """The loop's macro step from t (base step k), iterated to the tolerance."""
        if self.periodic:
            originals, stepped, active = self.members, self.stepped, None
        else:
            due = [i for i, c in enumerate(self.members) if k % c.multiplier == 0]
            originals = [self.members[i] for i in due]
            stepped = [self.stepped[i] for i in due]
            active = np.array([tm.dst in due and tm.src in due for tm in self.torn])
            if not active.any():     # no torn input changes within this step: nothing to iterate
                _run(originals, t, self.gauss_seidel, self.failures)
                return
        cp, x, tol = self.checkpoint, self.x, self.coupling.tolerance
        cp.save()
        g = self._delivered()
        x0 = g if self.last is None else g + (self.last - self.before)   # extrapolated
        x[:] = x0.tolist()
        self.method.start(np.where(np.maximum(self.peak, np.abs(g)) > 0.0, np.maximum(self.peak, np.abs(g)), 1.0))
        n = self.coupling.max_iterations
        for it in range(1, n + 1):
            _run(stepped, t, self.gauss_seidel, self.failures)
            xa, g = np.array(x), self._delivered()
            r = np.abs(g - xa)
            bound = tol * np.maximum(np.maximum(self.peak, np.abs(xa)), np.abs(g))
            if active is not None:
                r[~active] = 0.0
            if np.all(r <= bound):
                self.method.accept()
                break
            if it == n:
                self._not_converged(t, r, bound, it)
                break
            cp.restore()
            x[:] = self.method.next(xa, g).tolist()
        xa = np.array(x)
        self.peak = np.maximum(self.peak, np.abs(xa))
        if self.periodic:
            self.before, self.last = (xa if self.last is None else self.last), xa
        self.steps += 1
        self.iterations += it
        self.most = max(self.most, it)

    def _not_converged(self, t: float, r: np.ndarray, bound: np.ndarray, iterations: int) -> None:
        rel = r / np.where(bound > 0.0, bound / self.coupling.tolerance, 1.0)
        j = int(np.argmax(rel))
        if self.coupling.on_nonconvergence == "warn":
            self.failed += 1
            if rel[j] > self.worst[0]:
                self.worst = (float(rel[j]), t)
            return
        exc = ComponentError(
            f"iterative coupling of the loop {self.label} did not converge at t = {t:.6g} s: after {iterations} "
            f"iterations the residual of {self.torn[j].label} is {r[j]:.3g} ({rel[j]:.3g} relative to its scale, "
            f"tolerance {self.coupling.tolerance:g}); raise max_iterations, loosen the tolerance, try "
            "acceleration = 'iqn-ils' or a shorter step, or set on_nonconvergence = 'warn' to go on",
            component=self.names[self.torn[j].dst], time=t)
        raise exc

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
    """step(k) with the loops iterated; the other components step once as in the plain algorithm."""

    def __init__(self, plan: StepPlan, failures: StepFailures, loops: list[Loop]) -> None:
        self.plan = plan
        self.failures = failures
        self.loops = loops
        loop_of = {c.name: lp for lp in loops for c in lp.members}
        self.blocks: list[ComponentPlan | Loop] = []    # stepping order, a loop where its first member is
        for c in plan.components:
            lp = loop_of.get(c.name)
            if lp is None:
                self.blocks.append(c)
            elif lp not in self.blocks:
                self.blocks.append(lp)
        self.plain = [c for c in plan.components if c.name not in loop_of]
        self.finished = False

    def __call__(self, k: int) -> None:
        plan, failures = self.plan, self.failures
        t = plan.t0 + k * plan.h
        if plan.gauss_seidel:
            for b in self.blocks:
                if isinstance(b, Loop):
                    b.step(k, t)
                elif k % b.multiplier == 0:
                    _run((b,), t, True, failures)
            return
        due = [c for c in self.plain if k % c.multiplier == 0]
        for c in due:
            _guarded(failures, transfer, c)
        for c in due:
            _guarded(failures, do_step, c, t)
        for lp in reversed(self.loops):    # downstream first: every loop reads its sources' values at t
            lp.step(k, t)
        for c in due:
            _guarded(failures, fetch, c, failures)

    def finish(self) -> list[str]:
        """Free the loops' saved states; the notes on iterations and non-convergence (once)."""
        if self.finished:
            return []
        self.finished = True
        notes = []
        for lp in self.loops:
            lp.checkpoint.free()
            notes += lp.notes()
        return notes


def iterated_step(plan: StepPlan, failures: StepFailures, system: System, cycles: list[list[str]],
                  coupling: Coupling, notes: list[str]) -> IteratedStep | None:
    """The iterated step of `plan`, or None (with a note) when no loop has a Real input to iterate.

    Refuses (ConfigError) when a component on a loop cannot save and restore its state."""
    if not cycles:
        notes.append("experiment.coupling: the system has no loop (no components that feed each other): nothing "
                     "to iterate, every component steps once as without iterate")
        return None
    refuse_without_state(plan, [n for cyc in cycles for n in cyc], WHY)
    loops = []
    for cyc in cycles:
        lp = Loop(plan, [c for c in plan.components if c.name in cyc], system, coupling, failures)
        if lp.torn:
            loops.append(lp)
        else:
            notes.append(f"experiment.coupling: the loop {lp.label} has no Real connection to iterate; it steps "
                         "once as without iterate")
    if not loops:
        return None
    position = {c.name: i for i, c in enumerate(plan.components)}
    loops.sort(key=lambda lp: position[lp.names[0]])
    return IteratedStep(plan, failures, loops)
