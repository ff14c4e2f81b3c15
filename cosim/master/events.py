"""Hybrid co-simulation: the base step with FMI 3.0 event mode ([experiment] event_mode, cosim.fmi.event_mode).

One base step [t, t + h] is taken in pieces that end at events, so a discrete change in one FMU reaches its
neighbours at the time it happens:
  * a piece ends at the earliest time event the event-mode FMUs announced (nextEventTime) or at t + h;
  * the ops of the plan run over the piece (the interpreted step: the compiled step and the native kernel do
    not handle events);
  * when an FMU returned early at t_e (earlyReturnAllowed: a state event inside the piece), the FMUs stepped after
    it are asked to return early at t_e too (the master's intermediateUpdate callback, where they provide one);
    the others are rolled back to the piece's start (fmi3SetFMUState; the buffers as they were) and step to t_e;
  * at an event every event-mode FMU enters event mode; the master hands the connected values on and repeats
    fmi3UpdateDiscreteStates until the values no longer change (an event iteration), then fmi3EnterStepMode.
Clocks (`Clocks`, cosim.core.clocks): a time-based input clock (constant, fixed, calculated, tunable) ticks at its
shift after the start (the start itself, right after initialisation, for shift 0) and every interval after
(fmi3GetIntervalDecimal and fmi3GetShiftDecimal, else the XML's values); a countdown or changing one that interval
after the event where the FMU set it (a countdown interval 0: in that event); a triggered one when the output
clock connected to it ticks (fmi3GetClock after each fmi3UpdateDiscreteStates; an output clock of a
scheduled-execution FMU as it activates a partition: pieces also end at its ticks) and at the times the scenario
gives. A tick is an event: fmi3SetClock on the clocks that tick, then the event iteration, which hands a clocked
variable on only while a clock of its destination ticks.
The communication grid (the CSV's rows) stays as it is; with [output] events = true (algorithm.event_rows, the
recorder) each event adds a row just before it and one just after (the grid's own row where it falls on the grid).
`times` keeps the events' times for the run summary.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cosim.core.clocks import ClockSchedule
from cosim.core.clocks import same_instant_tolerance as tolerance
from cosim.core.component import EarlyReturns
from cosim.core.errors import ComponentError, ConfigError
from cosim.core.variables import Variable
from cosim.master.failures import StepFailures
from cosim.master.plan import StepPlan
from cosim.master.step import run_ops

MAX_PASSES = 100       # event iterations at one instant
MAX_PIECES = 10000     # pieces of one base step (events that never stop: a Zeno model)


def clocks_note(name: str, variables: Mapping[str, Variable]) -> tuple[str | None, str | None]:
    """(refusal, note) for the clocks of an FMU that does not run in event mode: the master ticks no clock of it,
    so an input clock is refused (what it activates, clocked variables and model partitions, would never run);
    output clocks are only not read (what they mark still happens inside the FMU)."""
    def described(clocks: list[Variable]) -> str:
        return "; ".join(f"{v.name} (intervalVariability {v.extra.get('interval_variability')}"
                         + (f", interval {v.extra['interval']:g} s" if "interval" in v.extra else "") + ")"
                         for v in clocks)
    inputs = [v for v in variables.values() if v.kind == "clock" and v.causality == "input"]
    outputs = [v for v in variables.values() if v.kind == "clock" and v.causality == "output"]
    refusal = (f"component {name!r} has input clocks: {described(inputs)}. Clocks are ticked in FMI 3.0 event mode "
               "only ([experiment] event_mode = true): else what they activate (clocked variables, model partitions) "
               "would never run" if inputs else None)
    note = (f"{name}: output clocks not read (clocks are ticked in event mode only): {described(outputs)}"
            if outputs else None)
    return refusal, note


class Clocks(ClockSchedule):
    """The input clocks of the event-mode FMUs (ClockSchedule), and the clock connections between them."""

    def __init__(self, components: Sequence[Any], connections: Sequence[Any], system: Any, t0: float) -> None:
        super().__init__(components, t0)
        self.links = [(system.component(c.src), c.src_var, system.component(c.dst), c.dst_var) for c in connections
                      if system.component(c.src).variable(c.src_var).kind == "clock"
                      and system.component(c.src).interface != "scheduled-execution"]   # those tick as they activate


class EventStep:
    """step(k): base step k in pieces that end at events (see the module docstring)."""

    def __init__(self, plan: StepPlan, failures: StepFailures, algorithm: Any) -> None:
        if any(c.multiplier != 1 for c in plan.components):
            raise ConfigError("event_mode = true runs every component at the base step: step_multiplier must be 1")
        if plan.linear_moves:   # their input derivatives are made for whole steps, not for pieces between events
            names = sorted({plan.components[m.comp].name for m in plan.linear_moves})
            raise ConfigError(f"event_mode = true steps in pieces between events, so input_approximation = 'linear' "
                              f"({', '.join(names)}) would extrapolate over the wrong span: use 'zoh'")
        self.plan, self.failures, self.algorithm = plan, failures, algorithm
        self.members = [c for c in plan.components if c.component.event_mode]
        self.early = any(c.component.early_return for c in self.members)
        self.rollback = self.early and len(plan.components) > 1   # alone, an FMU that returns early has no others
        self.early_returns = EarlyReturns()
        for c in self.members:
            c.component.early_returns = self.early_returns
        self.requested = 0   # FMUs that returned early at another's early return when asked to (no rollback)
        self.steps: list[float | None] = [None] * len(plan.components)
        system = algorithm.system
        self.clocks = Clocks([c.component for c in self.members], system.connections, system, plan.t0)
        # scheduled-execution FMUs whose output clocks tick input clocks of the members: pieces end at their ticks
        self.sources = [c.component for c in plan.components if c.component.fired is not None]
        # the connections of the event iteration: each with the clocks of its destination (clocked: None if not)
        self.transfers = [(conn, system.component(conn.dst),
                           system.component(conn.dst).variable(conn.dst_var).extra.get("clocks"))
                          for conn in system.connections
                          if system.component(conn.src).variable(conn.src_var).kind != "clock"]
        self.times: list[float] = []
        self.end = plan.t0

    def start(self) -> None:
        """The clocks that tick at the start time (shift 0, or given at t0): an event right after initialisation,
        so the first row holds its result (as the rows after later events)."""
        t0 = self.plan.t0
        if self.clocks.due(t0) or any(s.fired for s in self.sources):
            self._event(t0, record=False)   # the first row is the grid's own

    def __call__(self, k: int) -> None:
        plan = self.plan
        t, end = plan.t0 + k * plan.h, plan.t0 + (k + 1) * plan.h
        self.end = end
        for _ in range(MAX_PIECES):
            if t >= end - tolerance(end) or self.failures.terminations:   # a component ended the run: no more pieces
                return
            upto = min(min((c.component.next_event_time for c in self.members), default=math.inf),
                       self.clocks.next_time(), min((s.next_tick() for s in self.sources), default=math.inf))
            if not t + tolerance(t) < upto < end - tolerance(end):
                upto = end
            t = self._piece(t, upto)
            if any(c.component.event_pending for c in self.members) or self.clocks.due(t) or \
                    any(abs(c.component.next_event_time - t) <= tolerance(t) for c in self.members) or \
                    any(s.fired for s in self.sources):
                self._event(t)
        raise ComponentError(f"more than {MAX_PIECES} events in the base step from t = {plan.t0 + k * plan.h:.12g} s: "
                             "the event-mode FMUs do not leave the instant (a Zeno model?)")

    def _piece(self, t: float, upto: float) -> float:
        """Step every component from t to upto, or to the earliest early return; the time reached."""
        comps = self.plan.components
        states = [c.component.get_state() for c in comps] if self.rollback else None
        saved = [list(r.buffer) for c in comps for r in c.reads] if self.rollback else None
        try:
            self.early_returns.time = math.inf
            self._run(t, {c.index: upto - t for c in comps})
            if not self.early:
                return upto
            early = [c for c in self.members if c.component.reached < upto - tolerance(upto)]
            if not early:
                return upto
            t_e = min(c.component.reached for c in early)
            stopped = {c.index for c in early if c.component.reached <= t_e + tolerance(t_e)}
            self.requested += sum(1 for c in early if c.index in stopped and not c.component.event_pending)
            if not self.rollback:
                return t_e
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

    def _event(self, t: float, record: bool = True) -> None:
        """The event iteration at t with every event-mode FMU in event mode; the buffers then hold its result."""
        members = [c.component for c in self.members]
        rows = self.algorithm.event_rows if record else None
        if rows is not None:
            rows.record_at(t)
        for comp in members:
            comp.enter_event_mode()
        due = self.clocks.due(t)
        self.clocks.consume(due)
        active = {(clock.comp, clock.name) for clock in due}
        for clock in due:
            clock.comp.tick([clock.name])
        self._fired(active)
        transfer = self.algorithm.transfer
        previous, triggered = None, False
        for _ in range(MAX_PASSES):
            values = [transfer(conn) for conn, dst, clocks in self.transfers
                      if clocks is None or any((dst, c) in active for c in clocks)]
            if values == previous and not triggered:   # the last pass saw these inputs and clocks: settled
                break
            for c in self.members:
                if c.component.update_discrete_states():
                    self.failures.fail(c.index, c.component.termination(t))
            triggered = self._trigger(active, t) | self._countdowns_now(t, active) | self._fired(active)
            previous = values
        else:
            raise ComponentError(f"the event iteration at t = {t:.12g} s did not settle in {MAX_PASSES} passes: the "
                                 "connected values keep changing between the event-mode FMUs")
        for comp in members:
            comp.enter_step_mode()
        for c in self.plan.components:
            for r in c.reads:
                r.fetch()
        if rows is not None and t < self.end - tolerance(self.end):
            rows.record_at(t)
        self.clocks.reported(t)
        self.times.append(t)

    def _countdowns_now(self, t: float, active: set) -> bool:
        """Tick the countdown clocks the last pass set to 0 (they tick at this instant); whether any did."""
        self.clocks.reported(t)
        now = [c for c in self.clocks.due(t) if (c.comp, c.name) not in active]
        self.clocks.consume(now)
        for clock in now:
            clock.comp.tick([clock.name])
            active.add((clock.comp, clock.name))
        return bool(now)

    def _trigger(self, active: set, t: float) -> bool:
        """Tick the input clocks whose connected output clocks ticked in the last pass (a scheduled-execution FMU's:
        its partition runs now, so the next pass hands its outputs on); whether any did."""
        ticked: dict[tuple[Any, str], bool] = {}   # fmi3GetClock deactivates an output clock: read each once
        triggered = False
        for src, src_clock, dst, dst_clock in self.clocks.links:
            if (src, src_clock) not in ticked:
                ticked[src, src_clock] = src.ticked([src_clock])[0]
            if ticked[src, src_clock]:
                if dst.interface == "scheduled-execution":
                    dst.activate(dst_clock, t)
                else:
                    dst.tick([dst_clock])
                    active.add((dst, dst_clock))
                triggered = True
        return triggered

    def _fired(self, active: set) -> bool:
        """Tick the input clocks that output clocks of scheduled-execution FMUs ticked (at this instant: pieces end
        at their ticks); whether any did."""
        fired = False
        for source in self.sources:
            for _, dst, name in source.fired:
                dst.tick([name])
                active.add((dst, name))
                fired = True
            source.fired.clear()
        return fired

    def note(self) -> str:
        """For the run summary: how the events were handled."""
        names = ", ".join(c.name for c in self.members)
        asked = (f"; {self.requested} early return{'s' if self.requested != 1 else ''} at another's asked for "
                 "through intermediateUpdate instead of a rollback" if self.requested else "")
        how = ("early return allowed, the others rolled back to an early return (fmi3GetFMUState/SetFMUState)" + asked
               if self.early else
               "at the end of a communication step or at an announced time event (earlyReturnAllowed = false)")
        return (f"event mode ({names}): {len(self.times)} event{'s' if len(self.times) != 1 else ''} handled, "
                f"{how}; the interpreted step (the compiled step and the native kernel do not handle events)")
