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

Break points, which a step never crosses: the stop time (and any time the execution runs to), the base steps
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
from collections.abc import Sequence

from cosim.core.errors import ConfigError
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.master.algorithm import FixedStepAlgorithm
from cosim.master.checkpoint import Checkpoint, refuse_without_state
from cosim.master.failures import StepFailures
from cosim.master.plan import ComponentPlan, LinearMove, StepPlan
from cosim.master.step import run_ops
from cosim.master.step_error import CouplingError, EnergyResidual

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


class VariableStepAlgorithm(FixedStepAlgorithm):
    """The fixed-step algorithm's plan stepped by a controlled step ([experiment.step_control]): do_step(t, t_max)
    takes one accepted step (VariableStepLoop). Its refusals come with initialize(), before a run, so `cosim
    validate` reports them too."""

    variable_step = True
    python_only = "[experiment.step_control]"
    loop: VariableStepLoop | None = None

    def initialize(self, observed: Sequence[tuple[str, str]] = (), debug: bool = False) -> None:
        super().initialize(observed, debug)
        self.loop = VariableStepLoop(self.system, self.experiment, self.step_plan, self.failures)

    def do_step(self, t: float, t_max: float) -> float:
        return self.loop.do_step(t, t_max)

    def finish(self) -> None:
        """The step-control summary note; its saved states released before the components are freed."""
        super().finish()
        loop = self.loop
        if loop is None:
            return
        if loop.accepted:
            self.notes.append(loop.summary())
        try:
            loop.free()
        except Exception:
            pass    # a component that failed may not release a state; freeing it releases everything


class VariableStepLoop:
    """The step controller of one run: one accepted macro step at a time, rolled back and shortened while the
    error estimate is above the tolerance."""

    def __init__(self, system: System, exp: Experiment, plan: StepPlan, failures: StepFailures) -> None:
        self.control = control = exp.step_control
        self.plan = plan
        self.failures = failures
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
        self.error = (EnergyResidual(system, plan, control.bonds, control.tolerance)
                      if control.method == "energy" else
                      CouplingError(system, plan, followers, control.tolerance))
        self._linear = plan.linear_moves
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

    # the step --------------------------------------------------------------------------------------
    def do_step(self, t: float, t_max: float) -> float:
        """One accepted macro step from t, not past t_max nor a sample instant; its end time (with a request to end
        the run, the end of the try it came in)."""
        if not self._started:        # the peaks of the coupling signals start at their initial values
            self.error.start()
            self.error.accepted()
            self._started = True
        control = self.control
        brk = min(t_max, self._next_sample(t))
        span, h = brk - t, self.h
        if span <= h * (1.0 + _EPS):
            h = span
        elif span < 2.0 * h:
            h = 0.5 * span
        self.error.start()
        self.checkpoint.save()
        h, err, retried, jump = self._take(t, h)
        self.accepted += 1
        if self.failures.terminations:
            return t + h
        self.error.accepted()
        self.h_prev = h
        self.smallest, self.largest = min(self.smallest, h), max(self.largest, h)
        if not jump:      # after a jump: go on with the step proposed before it
            factor = max(SHRINK, min(1.0 if retried else GROW, SAFETY / err if err > 0 else GROW))
            # a step shortened to a break point says nothing against the step proposed before it
            self.h = min(control.max_step, max(control.min_step, h * factor,
                                               self.h if h < self.h and not retried else 0.0))
        return brk if h == span else t + h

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
