"""FMI 3.0 scheduled execution (`interface = "scheduled-execution"`): the master runs the FMU's model partitions,
one per input clock, with fmi3ActivateModelPartition at the clock's ticks.

The FMU is a component like a co-simulation one: the ticks at the start time are activated right after
initialisation, and its step from t to t + h activates, in time order, every tick in (t, t + h], and at one
instant the due partitions in priority order (the lower `priority` value first). A time-based clock (constant,
fixed, calculated, tunable) ticks at its shift after the start (the start itself for shift 0) and every interval
after it; a countdown (or changing) clock its interval after the activation where the FMU set it (a countdown
interval 0: at that instant, after the partition that set it); a triggered clock when an output clock connected
to it ticked in a partition (`[[connections]] from = "se.out_clock" to = "other.in_clock"`: this FMU or another
scheduled-execution FMU stepped after it), or in an event of an FMU in event mode (`activate`, in that event), and
at the times the scenario gives (`ticks = { in_clock = [...] }`). Its own output clocks tick input clocks of
scheduled-execution FMUs directly and those of FMUs in event mode through `fired` (cosim.master.events).
Before each activation the master sets the connected inputs from their sources' values then (so a partition sees
an output another partition set earlier at the same instant or in the same step), and after it reads the output
clocks (fmi3GetClock) and the countdown intervals (fmi3GetIntervalDecimal), which is what the FMU's clockUpdate
callback announces. Outputs are read between steps, as for co-simulation.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from cosim.core.clocks import ClockSchedule
from cosim.core.clocks import same_instant_tolerance as tolerance
from cosim.core.errors import ComponentError, ConfigError, FMUError
from cosim.fmi.cosimulation import FMUComponent

MAX_ACTIVATIONS = 10000   # partitions at one instant (triggered clocks that trigger each other without end)


class SEComponent(FMUComponent):
    """A scheduled-execution FMU (see the module docstring)."""

    interface = "scheduled-execution"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.triggers: dict[str, list[tuple[Any, str]]] = {}   # output clock -> (component, input clock) it ticks
        self._triggered: list[tuple[str, float]] = []   # ticks from another FMU's output clock before initialisation
        self._reached = -math.inf                         # where the last step ended
        self.feed: Callable[[], None] = lambda: None      # the master: set the connected inputs from their sources
        self.fired: list[tuple[float, Any, str]] | None = None   # ticks for FMUs in event mode, until the master takes them
        inputs = [v for v in self.variables.values() if v.kind == "clock" and v.causality == "input"]
        if not inputs:
            raise ConfigError(f"component {self.name!r}: a scheduled-execution FMU needs input clocks (each "
                              "activates a model partition); this one has none")
        self._priority = {v.name: v.extra.get("priority", 0) for v in inputs}
        self._outputs = [v.name for v in self.variables.values() if v.kind == "clock" and v.causality == "output"]
        self._schedule: ClockSchedule | None = None

    def _missing_interface(self, md: Any) -> str:
        if getattr(md, "scheduledExecution", None) is None:
            return (f"component {self.name!r}: FMU {str(self.path)!r} has no ScheduledExecution interface; "
                    "load it with interface = \"co-simulation\" or \"model-exchange\"")
        return super()._missing_interface(md)

    def _fmpy_class(self) -> type:
        from fmpy.fmi3 import FMU3ScheduledExecution

        return FMU3ScheduledExecution

    def _instantiate_instance(self) -> None:
        from cosim.fmi.fmu_log import fmi3_logger

        try:
            self._fmu.instantiate(loggingOn=self._logging, logMessage=fmi3_logger(self.log_message))
        except Exception as exc:
            raise FMUError(f"component {self.name!r}: fmi3InstantiateScheduledExecution failed ({exc}); "
                           f"FMU log: {self.log_tail()}") from None

    def connect_clock(self, output: str, dst: Any, input_: str) -> None:
        """A clock connection: the output clock triggers the (triggered) input clock of dst: this FMU or another
        scheduled-execution one, or an FMU in event mode (the master ticks it in an event at that time:
        cosim.master.events takes `fired`)."""
        var = dst.variables.get(input_)
        if output not in self._outputs or var is None or var.kind != "clock" or var.causality != "input":
            raise ConfigError(f"{self.name}.{output} -> {dst.name}.{input_} must connect an output clock to an input "
                              "clock")
        if dst.interface != "scheduled-execution":
            self.fired = []
        self.triggers.setdefault(output, []).append((dst, input_))

    def activate(self, name: str, t: float) -> None:
        """An output clock of an FMU in event mode ticked this one's input clock `name` in the event at t, where
        this FMU stands: its partition runs now (with those due at t)."""
        self.trigger(name, t)
        self._instant(t)

    def next_tick(self) -> float:
        """When the next partition is due (inf: none is known)."""
        return self._schedule.next_time()

    def trigger(self, name: str, t: float) -> None:
        """Another FMU's output clock ticked this one's input clock `name` at t: its partition runs at t."""
        if self._schedule is None:
            self._triggered.append((name, t))
            return
        if t < self._reached - tolerance(self._reached):
            raise ComponentError(f"component {self.name!r}: input clock {name!r} was triggered at t = {t:.12g} s, "
                                 f"after this FMU had stepped to {self._reached:.12g} s: the FMU whose output clock "
                                 "triggers it must step first (Gauss-Seidel, or [experiment] order)",
                                 component=self.name)
        self._schedule.trigger(next(c for c in self._schedule.inputs if c.name == name), t)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode")
        self._schedule = ClockSchedule([self], self._start_time)
        for name, t in self._triggered:
            self.trigger(name, t)
        self._reached = self._start_time
        if self._schedule.next_time() <= self._start_time + tolerance(self._start_time):
            self._instant(self._start_time)

    def reset(self) -> None:
        """fmi3Reset, and the clocks as before initialisation (a sweep's kept system runs again): a tick another
        FMU's output clock gives at the next start waits for exit_initialization, not for the last run's schedule."""
        super().reset()
        self._schedule, self._triggered, self._reached = None, [], -math.inf
        if self.fired:
            self.fired.clear()

    def get_state(self) -> Any:
        """The FMU's state with where its clocks stand: a rollback (event mode's early return) takes back the ticks
        activated since."""
        return super().get_state(), self._schedule.snapshot(), self._reached

    def set_state(self, state: Any) -> None:
        fmu_state, schedule, self._reached = state
        super().set_state(fmu_state)
        self._schedule.restore(schedule)
        if self.fired:   # the ticks since were taken back (the master took those before)
            self.fired.clear()

    def free_state(self, state: Any) -> None:
        super().free_state(state[0])

    def stepper(self) -> Callable[[float, float], None]:
        def step(t: float, h: float) -> None:
            end = t + h
            while self._schedule.next_time() <= end + tolerance(end):
                self._instant(self._schedule.next_time())
            self._reached = end
        return step

    def _instant(self, now: float) -> None:
        """Every partition due at `now`, in priority order, with the triggered ones their output clocks tick and
        the countdown ones set to 0 there."""
        schedule = self._schedule
        ticks = schedule.due(now)
        schedule.advance(ticks, now)
        due, done = {c.name for c in ticks}, set()
        for _ in range(MAX_ACTIVATIONS):
            pending = sorted(due - done, key=lambda n: (self._priority[n], n))
            if not pending:
                return
            name = pending[0]
            self.feed()
            self._call("activateModelPartition", self.variable(name).vr, now)
            done.add(name)
            if self._outputs:
                for out, ticked in zip(self._outputs, self.ticked(self._outputs)):
                    if ticked:
                        for dst, input_ in self.triggers.get(out, ()):
                            if dst is self:
                                due.add(input_)
                            elif dst.interface == "scheduled-execution":
                                dst.trigger(input_, now)
                            else:
                                self.fired.append((now, dst, input_))
            schedule.reported(now)
            now_too = schedule.due(now)   # countdown clocks set to 0
            schedule.consume(now_too)
            due.update(c.name for c in now_too)
        raise ComponentError(f"component {self.name!r}: more than {MAX_ACTIVATIONS} partitions at t = {now:.12g} s",
                             component=self.name)
