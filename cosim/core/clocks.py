"""FMI 3.0 clock kinds as the master schedules them (cosim.master.events, cosim.fmi.scheduled_execution)."""
from __future__ import annotations

PERIODIC = ("constant", "fixed", "calculated", "tunable")   # tick at shift + k interval
REPORTED = ("changing", "countdown")                        # tick the interval the FMU reports after the last event
CHANGED = 2                                                 # fmi3IntervalChanged


def same_instant_tolerance(t: float) -> float:
    """Times closer than this are the same instant (an event's, a tick's)."""
    return 1e-12 * (1.0 + abs(t))
