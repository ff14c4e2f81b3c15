"""FMI 3.0 clock kinds as the master schedules them (cosim.master.events, cosim.fmi.scheduled_execution)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cosim.core.errors import ComponentError

PERIODIC = ("constant", "fixed", "calculated", "tunable")   # tick at shift + k interval
REPORTED = ("changing", "countdown")                        # tick the interval the FMU reports after the last event
CHANGED = 2                                                 # fmi3IntervalChanged


def same_instant_tolerance(t: float) -> float:
    """Times closer than this are the same instant (an event's, a tick's)."""
    return 1e-12 * (1.0 + abs(t))


@dataclass
class InputClock:
    comp: Any
    name: str
    kind: str
    next: float = math.inf
    period: float = 0.0


class ClockSchedule:
    """When each input clock of some components ticks next: a time-based one at its shift after t0 and every
    interval after; a countdown or changing one at the interval its FMU reports (fmi3GetIntervalDecimal) after an
    event; a triggered one never by itself. The components provide intervals() and shifts() (cosim.fmi.event_mode)."""

    def __init__(self, components: Sequence[Any], t0: float) -> None:
        self.inputs = [InputClock(comp, v.name, v.extra.get("interval_variability") or "triggered")
                       for comp in components for v in comp.variables.values()
                       if v.kind == "clock" and v.causality == "input"]
        for clock in self.inputs:
            if clock.kind in PERIODIC:
                clock.period = self._period(clock)
                shift = clock.comp.shifts([clock.name])[0]
                clock.next = t0 + (shift if shift > 0 else clock.period)
        self.reported(t0)

    @staticmethod
    def _period(clock: InputClock) -> float:
        interval, qualifier = clock.comp.intervals([clock.name])[0]
        if qualifier != CHANGED or not interval > 0:
            interval = clock.comp.variable(clock.name).extra.get("interval") or 0.0
        if not interval > 0:
            raise ComponentError(f"component {clock.comp.name!r}: input clock {clock.name!r} ({clock.kind}) has no "
                                 "interval (fmi3GetIntervalDecimal, intervalDecimal)", component=clock.comp.name)
        return interval

    def reported(self, t: float) -> None:
        """A countdown or changing clock set at t ticks its interval after t."""
        for clock in self.inputs:
            if clock.kind in REPORTED:
                interval, qualifier = clock.comp.intervals([clock.name])[0]
                if qualifier == CHANGED and interval > 0:
                    clock.next = t + interval

    def next_time(self) -> float:
        return min((c.next for c in self.inputs), default=math.inf)

    def due(self, t: float) -> list[InputClock]:
        return [c for c in self.inputs if abs(c.next - t) <= same_instant_tolerance(t)]

    def advance(self, due: Sequence[InputClock], t: float) -> None:
        """After the event at t: the next ticks of the clocks that ticked, and the intervals set there."""
        for clock in due:
            clock.next = clock.next + clock.period if clock.kind in PERIODIC else math.inf
        self.reported(t)
