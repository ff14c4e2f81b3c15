"""Hybrid co-simulation: the base step with FMI 3.0 event mode ([experiment] event_mode, cosim.fmi.event_mode).

One base step [t, t + h] is taken in pieces that end at events, so a discrete change in one FMU reaches its
neighbours at the time it happens:
  * a piece ends at the earliest time event the event-mode FMUs announced (nextEventTime) or at t + h;
  * the ops of the plan run over the piece (the interpreted step: the compiled step and the native kernel do
    not handle events);
  * when an FMU returned early at t_e (earlyReturnAllowed: a state event inside the piece), the others are
    rolled back to the piece's start (fmi3SetFMUState; the buffers as they were) and step to t_e only;
  * at an event every event-mode FMU enters event mode; the master hands the connected values on and repeats
    fmi3UpdateDiscreteStates until the values no longer change (an event iteration), then fmi3EnterStepMode.
The communication grid (the CSV's rows) stays as it is; `events` counts the events handled and `times` keeps
their times for the run summary.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from cosim.core.errors import ComponentError, ConfigError
from cosim.master.failures import StepFailures
from cosim.master.plan import StepPlan
from cosim.master.step import run_ops

MAX_PASSES = 100       # event iterations at one instant
MAX_PIECES = 10000     # pieces of one base step (events that never stop: a Zeno model)


def tolerance(t: float) -> float:
    """Times closer than this are the same instant."""
    return 1e-12 * (1.0 + abs(t))


class EventStep:
    """step(k): base step k in pieces that end at events (see the module docstring)."""

    def __init__(self, plan: StepPlan, failures: StepFailures, algorithm: Any) -> None:
        if any(c.multiplier != 1 for c in plan.components):
            raise ConfigError("event_mode = true runs every component at the base step: step_multiplier must be 1")
        self.plan, self.failures, self.algorithm = plan, failures, algorithm
        self.members = [c for c in plan.components if c.component.event_mode]
        self.early = any(c.component.early_return for c in self.members)
        self.steps: list[float | None] = [None] * len(plan.components)
        self.times: list[float] = []

    def __call__(self, k: int) -> None:
        plan = self.plan
        t, end = plan.t0 + k * plan.h, plan.t0 + (k + 1) * plan.h
        for _ in range(MAX_PIECES):
            if t >= end - tolerance(end):
                return
            upto = min((c.component.next_event_time for c in self.members), default=math.inf)
            if not t + tolerance(t) < upto < end - tolerance(end):
                upto = end
            t = self._piece(t, upto)
            if any(c.component.event_pending for c in self.members) or \
                    any(abs(c.component.next_event_time - t) <= tolerance(t) for c in self.members):
                self._event(t)
        raise ComponentError(f"more than {MAX_PIECES} events in the base step from t = {plan.t0 + k * plan.h:.12g} s: "
                             "the event-mode FMUs do not leave the instant (a Zeno model?)")

    def _piece(self, t: float, upto: float) -> float:
        """Step every component from t to upto, or to the earliest early return; the time reached."""
        comps = self.plan.components
        states = [c.component.get_state() for c in comps] if self.early else None
        saved = [list(r.buffer) for c in comps for r in c.reads] if self.early else None
        try:
            self._run(t, {c.index: upto - t for c in comps})
            if not self.early:
                return upto
            early = [c for c in self.members if c.component.event_pending and
                     c.component.reached < upto - tolerance(upto)]
            if not early:
                return upto
            t_e = min(c.component.reached for c in early)
            stopped = {c.index for c in early if c.component.reached <= t_e + tolerance(t_e)}
            self._restore(states, saved, stopped)
            self._run(t, {c.index: t_e - t for c in comps if c.index not in stopped})
            return t_e
        finally:
            if states is not None:
                for c, s in zip(comps, states):
                    c.component.free_state(s)

    def _run(self, t: float, steps: dict[int, float]) -> None:
        for i in range(len(self.steps)):
            self.steps[i] = steps.get(i)
        run_ops(self.plan.ops, t, self.steps, self.failures)

    def _restore(self, states: Sequence[Any], saved: Sequence[list], stopped: set[int]) -> None:
        """The components not in `stopped` back at the piece's start, with every buffer they read from then."""
        values = iter(saved)
        for c, s in zip(self.plan.components, states):
            for r in c.reads:
                before = next(values)
                if c.index not in stopped:
                    r.buffer[:] = before
            if c.index not in stopped:
                c.component.set_state(s)
                if c.component.event_mode:
                    c.component.event_pending = False

    def _event(self, t: float) -> None:
        """The event iteration at t with every event-mode FMU in event mode; the buffers then hold its result."""
        members = [c.component for c in self.members]
        for comp in members:
            comp.enter_event_mode()
        transfer = self.algorithm._transfer
        connections = self.algorithm.system.connections
        previous = None
        for _ in range(MAX_PASSES):
            values = [transfer(conn) for conn in connections]
            if values == previous:    # the last pass saw these inputs: settled
                break
            for c in self.members:
                if c.component.update_discrete_states():
                    self.failures.fail(c.index, c.component._terminated(t))
            previous = values
        else:
            raise ComponentError(f"the event iteration at t = {t:.12g} s did not settle in {MAX_PASSES} passes: the "
                                 "connected values keep changing between the event-mode FMUs")
        for comp in members:
            comp.enter_step_mode()
        for c in self.plan.components:
            for r in c.reads:
                r.fetch()
        self.times.append(t)

    def note(self) -> str:
        """For the run summary: how the events were handled."""
        names = ", ".join(c.name for c in self.members)
        how = ("early return, the others rolled back to the event (fmi3GetFMUState/SetFMUState)" if self.early else
               "at the end of a communication step or at an announced time event (earlyReturnAllowed = false)")
        return (f"event mode ({names}): {len(self.times)} event{'s' if len(self.times) != 1 else ''} handled, "
                f"{how}; the interpreted step (the compiled step and the native kernel do not handle events)")
