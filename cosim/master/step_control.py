"""Step-size control: the master chooses each communication step from an error estimate, rolls rejected
steps back and grows the step after accepted ones ([experiment.step_control]).

One macro step from t to t + h runs the algorithm's ops (in its order, Gauss-Seidel or Jacobi) with a step h
given per call (inputs held over the step, or with input_approximation = "linear" interpolated from a source that is
already at t + h and extrapolated with the slope of the last accepted step from one that is not), then judges it
with the estimate of `method` (cosim/master/step_error.py: "error", the coupling signals' change or
extrapolation error; "energy", the energy residual of power bonds as in ECCO).

The estimate err is the ratio of the step taken to the largest one the tolerance allows. A step with err <= 1 is
accepted; else every component and every plan buffer is restored from the Checkpoint taken before the step, and
the step is tried again shorter. The controller is the elementary one, h_new = h * clamp(0.9 / err, 0.2, 2)
(that is h * clamp(0.9 * eps^(-1/q), 0.2, 2) for the estimate eps of order q; no growth right after a
rejection), clamped to [min_step, max_step]. A step at min_step is accepted even above the tolerance, and so is
one whose error did not fall when it was shortened (a jump): both are counted.

Break points, which a step never crosses: the stop time (and any time run_until is asked for), the base steps
at which a manipulator (timed events, ramps) acts, and the sample instants of components with a fixed sample
time: step_multiplier N > 1 (period N * [experiment] step) or, for an FMU that cannot handle variable steps, its
declared fixedInternalStepSize (an FMU that can follows the variable step, whatever its internal step). Such a
component steps exactly one period from each of its sample instants, in the macro step that starts there (as in
fixed-step multi-rate), holds its inputs in between, and is left out of the error estimate (its held outputs
change by design; no step size makes that smaller). It may be one that cannot handle variable steps: it always
gets the same step.
"""
from __future__ import annotations

import math
import time as _time
from typing import Any

from cosim.core.errors import ComponentError, ConfigError, CosimError, locate
from cosim.master.checkpoint import Checkpoint, refuse_without_state
from cosim.master.observers import overrides
from cosim.master.plan import ComponentPlan, LinearMove, StepPlan
from cosim.master.step import run_ops
from cosim.master.step_error import CouplingError, EnergyResidual
from cosim.master.timeout import RunTimeout

SAFETY, SHRINK, GROW = 0.9, 0.2, 2.0
_EPS = 1e-9     # relative: times closer than this (of the step) are the same instant


def sample_period(c: ComponentPlan, base_step: float) -> float | None:
    """The fixed sample time of c (None: it follows the variable step).

    An FMU's fixedInternalStepSize is no sample time (FMI 3.0: it takes any communication step), so it is one
    only for an FMU that cannot handle variable steps: stepping it by its internal step is the one way to run it.
    """
    if c.multiplier > 1:
        return base_step * c.multiplier
    if c.component.capabilities.can_handle_variable_step:
        return None
    return c.component.fixed_internal_step or None


class VariableStepLoop:
    """The variable-step loop of one Execution (made after its plan is prepared: the refusals come before a run,
    so `cosim validate` reports them too)."""

    def __init__(self, execution: Any) -> None:
        self.execution = execution
        exp = execution.experiment
        self.control = control = exp.step_control
        alg = execution.algorithm
        plan: StepPlan = alg.step_plan
        self.plan = plan
        self.failures = alg.failures
        self.t0, self.base = float(exp.start), float(exp.step)
        if exp.coupling is not None and exp.coupling.iterate:
            raise ConfigError("[experiment.step_control] and [experiment.coupling] iterate = true cannot be combined "
                              "(iterating inside a controlled step is not supported): use one of them")
        self.period = [sample_period(c, self.base) for c in plan.components]
        self._steps: list[float | None] = [None] * len(plan.components)   # per component: its step now, or None
        self._refuse(plan)
        self.held_me: list[str] = []   # model exchange with held inputs: steps of about tolerance / |dy/dt|
        for c in plan.components:   # model exchange: the integrator's own error far below the estimate's
            if c.component.limit_tolerance(control.tolerance):
                if any(not isinstance(m, LinearMove) for w in c.writes for m in w.moves):
                    self.held_me.append(c.name)
        self.checkpoint = Checkpoint(plan)
        followers = {c.name for c, p in zip(plan.components, self.period) if p is None}
        self.error = (EnergyResidual(execution.system, plan, control.bonds, control.tolerance)
                      if control.method == "energy" else
                      CouplingError(execution.system, plan, followers, control.tolerance))
        self._linear = plan.linear_moves
        self.t = self.t0
        self.h = min(max(self.base, control.min_step), control.max_step)
        self.h_prev = self.h           # the last accepted step: linear inputs extrapolate the slope over it
        self.accepted = self.rejected = self.forced = self.jumps = 0
        self._started = False
        self.smallest, self.largest = math.inf, 0.0

    # refusals and bookkeeping ---------------------------------------------------------------------
    def _refuse(self, plan: StepPlan) -> None:
        sampled = [c for c, p in zip(plan.components, self.period) if p is not None]
        sources = {id(r.buffer) for c in sampled for r in c.reads}
        mixed = sorted({c.name for c in plan.components for w in c.writes for m in w.moves if isinstance(
            m, LinearMove) and (c in sampled or id(m.src) in sources)})
        if mixed:
            raise ConfigError(f"[experiment.step_control]: input_approximation = 'linear' on a connection into or "
                              f"from a component with a fixed sample time ({', '.join(map(repr, mixed))}) is not "
                              "supported: use 'zoh' for it")
        fixed = [c.name for c, p in zip(plan.components, self.period)
                 if p is None and not c.component.capabilities.can_handle_variable_step]
        if fixed:
            raise ConfigError(f"[experiment.step_control] changes the communication step; "
                              f"{', '.join(map(repr, fixed))} cannot handle variable steps "
                              "(canHandleVariableCommunicationStepSize is false): give it a fixed sample time "
                              "(step_multiplier > 1) or run without step control")
        refuse_without_state(plan, [c.name for c in plan.components],
                             "[experiment.step_control] (rollback of rejected steps)")

    def _slopes(self, h: float) -> None:
        """Linear inputs over a step of h: interpolate from a source that is ahead over h, extrapolate the slope of
        the last accepted step from one that is not (the plan's moves take 1/H from these fields)."""
        for m in self._linear:
            m.inv_h = 1.0 / h if m.source_ahead else 1.0 / self.h_prev

    # the step --------------------------------------------------------------------------------------
    def step(self, t: float, h: float) -> None:
        """One macro step from t of size h: every component that follows the step steps h; a component with a
        sample time steps its period when t is one of its sample instants, else it holds."""
        steps = self._steps
        for c, p in zip(self.plan.components, self.period):
            if p is None:
                steps[c.index] = h
            else:
                n = (t - self.t0) / p
                steps[c.index] = p if abs(n - round(n)) <= _EPS * max(1.0, n) else None
        run_ops(self.plan.ops, t, steps, self.failures)

    # break points ----------------------------------------------------------------------------------
    def _next_sample(self, t: float) -> float:
        nxt = math.inf
        for p in self.period:
            if p is not None:
                n = math.floor((t - self.t0) / p + _EPS) + 1
                nxt = min(nxt, self.t0 + n * p)
        return nxt

    def _grid_index(self, t: float) -> int:
        """The first base step at or after t."""
        return math.ceil((t - self.t0) / self.base - _EPS)

    def _manipulate(self, t: float) -> float:
        """Apply the manipulators due at t; return the time the next one is due (inf: none)."""
        k = self._grid_index(t)
        on_grid = abs(self.t0 + k * self.base - t) <= _EPS * self.base
        nxt = math.inf
        for m in self.execution.manipulators:
            d = m.next_step(k)
            if d == k and on_grid:
                if k:                      # step 0: initialize() did it
                    m.before_step(k)
                d = m.next_step(k + 1)
            if d is not None:
                nxt = min(nxt, self.t0 + d * self.base)
        return nxt

    # the loop --------------------------------------------------------------------------------------
    def run_until(self, t_end: float) -> None:
        """Take accepted steps from self.t up to t_end (a break point), or until a component ends the run."""
        ex = self.execution
        if not self._started:        # the peaks of the coupling signals start at their initial values
            self.error.start()
            self.error.accepted()
            self._started = True
        ended = self.failures.terminations
        after = [f for o in ex.observers[1:] if (f := overrides(o, "after_step"))]
        before = [f for o in ex.observers if (f := overrides(o, "before_step"))]
        bar = None
        if ex.progress:
            from tqdm import tqdm
            bar = tqdm(total=ex.experiment.stop - self.t0, initial=self.t - self.t0, unit="s", leave=False,
                       mininterval=0.5, bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated")
        loop0 = _time.perf_counter()
        try:
            while t_end - self.t > _EPS * self.base and not ended:
                ex._limit.check()
                for f in before:
                    f(self.accepted)
                h = self._macro_step(t_end, after)
                if bar is not None:
                    bar.update(h)
        except CosimError as exc:
            self._annotate(exc, self.t)
            raise
        except RunTimeout as exc:
            if exc.time is None:
                locate(exc, self.t, f"step control, {self.accepted} accepted steps")
            raise
        finally:
            ex.result.loop_time += _time.perf_counter() - loop0
            ex.result.steps = self.accepted
            if bar is not None:
                bar.close()

    def _macro_step(self, t_end: float, after: list[Any]) -> float:
        """One accepted macro step from self.t, recorded and observed; the step taken."""
        t, control = self.t, self.control
        brk = min(t_end, self._manipulate(t), self._next_sample(t))
        span, h = brk - t, self.h
        if span <= h * (1.0 + _EPS):
            h = span
        elif span < 2.0 * h:
            h = 0.5 * span
        self.error.start()
        self.checkpoint.save()
        h, err, retried, jump = self._take(t, h)
        if self.failures.terminations:
            self._end_early(t, h, after)
            return h
        self.error.accepted()
        self.h_prev = h
        self.accepted += 1
        self.smallest, self.largest = min(self.smallest, h), max(self.largest, h)
        if not jump:      # after a jump: go on with the step proposed before it
            factor = max(SHRINK, min(1.0 if retried else GROW, SAFETY / err if err > 0 else GROW))
            # a step shortened to a break point says nothing against the step proposed before it
            self.h = min(control.max_step, max(control.min_step, h * factor,
                                               self.h if h < self.h and not retried else 0.0))
        self.t = t = brk if h == span else t + h
        if self.accepted % self.execution.recorder.every == 0 or t_end - t <= _EPS * self.base:
            self.execution.recorder.record_at(t)
        for f in after:
            f(self.accepted - 1)
        return h

    def _take(self, t: float, h: float) -> tuple[float, float, bool, bool]:
        """Step from t, shorter after each rejection, until accepted: (h, err, retried, jump). The try is accepted
        when err <= 1, at min_step (counted in `forced`), or when the error did not fall with the step (a jump
        in a coupling signal, such as friction reversing with the velocity, which no step size removes: counted in
        `jumps`): err > err_before * (h / h_before)^(1/2), half-way (in logarithms) between what a smooth
        signal gives, h / h_before (err is a step ratio, see step_error.py), and no change at all."""
        control, ended = self.control, self.failures.terminations
        before: tuple[float, float] | None = None
        retried = False
        while True:
            self._slopes(h)
            self.step(t, h)
            if ended:
                return h, 0.0, retried, False
            err = self.error.estimate(h, self.h_prev)
            if err <= 1.0:
                return h, err, retried, False
            if h <= control.min_step * (1.0 + _EPS):
                self.forced += 1
                return h, err, retried, False
            if before is not None and err > before[0] * math.sqrt(h / before[1]):
                self.jumps += 1
                return h, err, retried, True
            self.rejected += 1
            retried = True
            before = (err, h)
            self.checkpoint.restore()
            h = max(control.min_step, h * min(1.0, max(SHRINK, SAFETY / err)))

    def _annotate(self, exc: CosimError, t: float) -> None:
        if isinstance(exc, ComponentError) and exc.time is None:
            locate(exc, t, f"step control: in the step after {self.accepted} accepted steps")

    def _end_early(self, t: float, h: float, after: list[Any]) -> None:
        """A component asked to end the run in the step from t: as in the fixed-step loop, at the actual times."""
        self.t = self.execution.end_early(t, t + h, self.accepted, after)
        self.accepted += 1

    def summary(self) -> str:
        """The note for the run summary: accepted and rejected steps, the smallest and the largest step."""
        c = self.control
        text = (f"step control ({c.method}, tolerance {c.tolerance:g}): {self.accepted} accepted steps, "
                f"{self.rejected} rejected")
        if self.accepted:
            text += f"; step {self.smallest:.3g} .. {self.largest:.3g} s"
        if self.forced:
            text += f"; {self.forced} steps at min_step = {c.min_step:g} s were above the tolerance"
        if self.jumps:
            text += (f"; {self.jumps} steps accepted above the tolerance because their error did not fall with the "
                     "step (a jump in a coupling signal)")
        if self.held_me:
            text += (f"; model-exchange {', '.join(self.held_me)} with held inputs: input_approximation = \"linear\" "
                     "lets the steps grow (the wrapper interpolates them; docs/interop.md)")
        held = [f"{c.name} (every {p * 1e3:g} ms)" for c, p in zip(self.plan.components, self.period)
                if p is not None and c.multiplier == 1]
        if held:
            text += (f"; stepped by their fixedInternalStepSize with inputs held in between, as they cannot handle "
                     f"variable steps: {', '.join(held)}")
        return text

    def free(self) -> None:
        self.checkpoint.free()
