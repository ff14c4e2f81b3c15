"""FMI 3.0 clock kinds as the master schedules them (cosim.master.events, cosim.fmi.scheduled_execution)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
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
    first: float = 0.0          # a periodic clock's first tick (t0 + shift)
    count: int = 0              # ... and how many it has had: the next is first + count * period, without drift
    fraction: tuple[float, int, int, int] | None = None   # a constant clock's t0, shiftCounter, intervalCounter,
                                                          # resolution: the next is t0 + (shift + count interval) / res
    given: list[float] = field(default_factory=list)   # the ticks the scenario gives a triggered clock, latest first


class ClockSchedule:
    """When each input clock of some components ticks next: a time-based one at its shift after t0 (t0 itself for
    shift 0) and every interval after, as first + k interval with a whole k (0.3 s from 0.1 s ticks at exactly 0.1 +
    0.3 k, never drifting; a constant clock the XML gives as intervalCounter / resolution at t0 + (shiftCounter + k
    intervalCounter) / resolution, the counters summed in whole numbers); a countdown or changing one at the
    interval its FMU reports (fmi3GetIntervalDecimal) after an event (a countdown interval 0: at that instant); a
    triggered one when an output clock connected to it ticks, or at the times the scenario gives it (the component's
    `clock_ticks`). The components provide intervals() and shifts() (cosim.fmi.event_mode)."""

    def __init__(self, components: Sequence[Any], t0: float) -> None:
        self.inputs = [InputClock(comp, v.name, v.extra.get("interval_variability") or "triggered")
                       for comp in components for v in comp.variables.values()
                       if v.kind == "clock" and v.causality == "input"]
        for clock in self.inputs:
            extra = clock.comp.variable(clock.name).extra
            if clock.kind == "constant" and extra.get("resolution") and extra.get("interval_counter"):
                clock.fraction = (t0, extra.get("shift_counter", 0), extra["interval_counter"], extra["resolution"])
                clock.period = extra["interval_counter"] / extra["resolution"]
                clock.first = clock.next = t0 + clock.fraction[1] / clock.fraction[3]
            elif clock.kind in PERIODIC:
                clock.period = self._period(clock)
                clock.first = clock.next = t0 + max(clock.comp.shifts([clock.name])[0], 0.0)
            given = getattr(clock.comp, "clock_ticks", {}).get(clock.name)
            if given:
                clock.given = sorted(given, reverse=True)   # none before t0 (the algorithm refuses those)
                clock.next = clock.given.pop()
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
        """A countdown or changing clock set at t ticks its interval after t (a countdown one at t for interval 0)."""
        for clock in self.inputs:
            if clock.kind in REPORTED:
                interval, qualifier = clock.comp.intervals([clock.name])[0]
                if qualifier == CHANGED and (interval > 0 or (interval == 0 and clock.kind == "countdown")):
                    clock.next = t + interval

    def next_time(self) -> float:
        return min((c.next for c in self.inputs), default=math.inf)

    def due(self, t: float) -> list[InputClock]:
        return [c for c in self.inputs if abs(c.next - t) <= same_instant_tolerance(t)]

    def advance(self, due: Sequence[InputClock], t: float) -> None:
        """After the event at t: the next ticks of the clocks that ticked, and the intervals set there."""
        self.consume(due)
        self.reported(t)

    def trigger(self, clock: InputClock, t: float) -> None:
        """A tick of a triggered clock at t, besides those it has (one per instant)."""
        if any(abs(x - t) <= same_instant_tolerance(t) for x in (clock.next, *clock.given)):
            return
        clock.given += [t] + ([clock.next] if clock.next < math.inf else [])
        clock.given.sort(reverse=True)
        clock.next = clock.given.pop()

    def snapshot(self) -> list[tuple[float, int, list[float]]]:
        """Where every clock stands, for restore (a rollback of the FMU)."""
        return [(c.next, c.count, list(c.given)) for c in self.inputs]

    def restore(self, snapshot: Sequence[tuple[float, int, list[float]]]) -> None:
        for clock, (next_tick, count, given) in zip(self.inputs, snapshot):
            clock.next, clock.count, clock.given = next_tick, count, list(given)

    def consume(self, due: Sequence[InputClock]) -> None:
        """These clocks ticked: their next ticks."""
        for clock in due:
            if clock.fraction is not None:
                clock.count += 1
                t0, shift, interval, resolution = clock.fraction
                clock.next = t0 + (shift + clock.count * interval) / resolution
            elif clock.kind in PERIODIC:
                clock.count += 1
                clock.next = clock.first + clock.count * clock.period
            else:
                clock.next = clock.given.pop() if clock.given else math.inf
