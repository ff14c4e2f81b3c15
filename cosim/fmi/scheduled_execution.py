"""FMI 3.0 scheduled execution (`interface = "scheduled-execution"`): the master runs the FMU's model partitions,
one per input clock, with fmi3ActivateModelPartition at the clock's ticks.

The FMU is a component like a co-simulation one: its step from t to t + h activates, in time order, every tick in
(t, t + h], and at one instant the due partitions in priority order (the lower `priority` value first). A
time-based clock (constant, fixed, calculated, tunable) ticks at its shift after the start and every interval
after it; a countdown (or changing) clock its interval after the activation where the FMU set it; a triggered
clock when an output clock connected to it (`[[connections]] from = "se.out_clock" to = "se.in_clock"`, in the
same FMU) ticked in a partition. After each activation the master reads the output clocks (fmi3GetClock) and
the countdown intervals (fmi3GetIntervalDecimal), which is what the FMU's clockUpdate callback announces.
Inputs are set and outputs read between steps, as for co-simulation.
"""
from __future__ import annotations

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
        self.triggers: dict[str, list[str]] = {}   # output clock -> the input clocks it triggers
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

    def connect_clock(self, output: str, input_: str) -> None:
        """A clock connection inside this FMU: the output clock triggers the (triggered) input clock."""
        if input_ not in self._priority or output not in self._outputs:
            raise ConfigError(f"component {self.name!r}: {output} -> {input_} must connect an output clock to an "
                              "input clock of the same scheduled-execution FMU")
        self.triggers.setdefault(output, []).append(input_)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode")
        self._schedule = ClockSchedule([self], self._start_time)

    def stepper(self) -> Callable[[float, float], None]:
        def step(t: float, h: float) -> None:
            end = t + h
            while self._schedule.next_time() <= end + tolerance(end):
                self._instant(self._schedule.next_time())
        return step

    def _instant(self, now: float) -> None:
        """Every partition due at `now`, in priority order, with the triggered ones their output clocks tick."""
        ticks = self._schedule.due(now)
        self._schedule.advance(ticks, now)
        due, done = {c.name for c in ticks}, set()
        for _ in range(MAX_ACTIVATIONS):
            pending = sorted(due - done, key=lambda n: (self._priority[n], n))
            if not pending:
                return
            name = pending[0]
            self._call("activateModelPartition", self.variable(name).vr, now)
            done.add(name)
            if self._outputs:
                for out, ticked in zip(self._outputs, self.ticked(self._outputs)):
                    if ticked:
                        due.update(self.triggers.get(out, ()))
            self._schedule.reported(now)
        raise ComponentError(f"component {self.name!r}: more than {MAX_ACTIVATIONS} partitions at t = {now:.12g} s",
                             component=self.name)
