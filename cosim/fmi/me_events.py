"""The events of a model-exchange FMU, for MEComponent (cosim.fmi.model_exchange), as FMI 2.0 / 3.0 describe them:

* time events: the integrator stops exactly at the nextEventTime the FMU announced;
* state events: zero crossings of the event indicators, located by CVODE's root finding (scipy: bisection on
  the dense output to `event_tolerance`);
* step events: completedIntegratorStep, called where the integrator returns (each communication point and
  each event, as FMPy does), asks for event mode.

At an event the FMU enters event mode, its discrete states are iterated while newDiscreteStatesNeeded, the
continuous states are read back and the integrator restarts. An event exactly at a communication point is
handled before the step returns, so the outputs there are the values after the event. terminateSimulation ends
the run at the event's time. With record_events(names) (the master's [output] events = true) each event leaves
(t, the values just before it, the values just after it) in `event_rows`, which the master takes after the step
(cosim.master.event_rows).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from cosim.core.errors import ComponentError


class MEEvents:
    """Event handling of MEComponent: it uses the component's FMI calls (_call, get), its integrator (reset at
    each event), its time `_t` and next time event `_next_event`."""

    _t: float
    _next_event: float
    _event_names: list[str] | None
    event_rows: list[list]
    integrator: Any

    def _iterate_discrete_states(self) -> None:
        """Event mode: update discrete states while the FMU asks for it; record the next time event."""
        fn = "updateDiscreteStates" if self.is_fmi3 else "newDiscreteStates"
        for _ in range(1000):
            needed, terminate, _nominals, _values, defined, next_time = self._call(fn)
            if terminate:
                raise self.termination(self._t)
            if not needed:
                break
        else:
            raise ComponentError(f"component {self.name!r}: the event iteration at t = {self._t:g} s did not "
                                 "settle in 1000 passes", component=self.name)
        if defined and not next_time > self._t:
            raise ComponentError(f"component {self.name!r} announced its next time event at t = {next_time:.12g} s, "
                                 f"not after the current time {self._t:.12g} s (the standard asks for a later "
                                 "time)", component=self.name)
        self._next_event = float(next_time) if defined else math.inf

    def _handle_event(self, kind: str) -> None:
        self.events[kind] += 1
        self.event_log.append((self._t, kind))
        names = self._event_names
        if names is not None:   # the left limit: the values at the event time before event mode
            row = [self._t, self.get(names), None]
            self.event_rows.append(row)
        self._call("enterEventMode")
        self._iterate_discrete_states()
        self._call("enterContinuousTimeMode")
        if names is not None:
            row[2] = self.get(names)
        self.integrator.reset(self._t)

    def record_events(self, names: Sequence[str] | None) -> None:
        """At each event from now on, keep the values of `names` just before and just after it in `event_rows`
        (None: no more)."""
        self._event_names = list(names) if names is not None else None
        self.event_rows = []

    def take_event_rows(self) -> list[list]:
        """The [t, before, after] of the events since the last call, oldest first (after None: the FMU ended the
        run in that event's iteration)."""
        rows = self.event_rows
        if rows:
            self.event_rows = []
        return rows

    def _completed_step(self) -> bool:
        """completedIntegratorStep, called even where the FMU declares it not needed (completedIntegratorStepNotNeeded
        allows skipping it): it is where an FMU asks to terminate between events."""
        inst, enter, stop = self._completed_args
        st = self._completed_call(inst, bool(self._no_restore), enter, stop)
        if st > 1:
            raise self.status_error(("fmi3" if self.is_fmi3 else "fmi2") + "CompletedIntegratorStep", st)
        if self._stop_flag.value:
            raise self.termination(self._t)
        return bool(self._enter.value)
