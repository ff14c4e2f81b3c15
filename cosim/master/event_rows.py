"""[output] events = true for model-exchange FMUs: a row just before and one just after each event, as FMPy's
result (record_events) and the Modelica tools' result files have them.

A model-exchange component handles its events inside its step (cosim.fmi.me_events: time, state and step
events); given the names of its recorded variables (record_events), it keeps their values at the event time before
event mode (the left limit) and after the event iteration. After each step the master takes them and writes, before
the step's own row, two rows per event at its time: the component's columns hold those values; every other column
holds its value at the last communication point at or before the event (the step's start for an event inside the
step, the values after the step for one on its end), as the master knows nothing newer. An event on the end of a
step writes only the row before it where the step's row is recorded: that row is the one after the event.
The event-mode rows of FMI 3.0 co-simulation FMUs are cosim.master.events'.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from cosim.core.clocks import same_instant_tolerance
from cosim.core.errors import CosimError
from cosim.master.recorder import Recorder


def records_events(comp: Any) -> bool:
    """Whether the component handles events inside its step whose values it keeps (record_events): model exchange."""
    return comp.interface == "model-exchange"


class EventRows:
    """The event rows of the model-exchange components `components` into `recorder` (after its start)."""

    def __init__(self, recorder: Recorder, components: Sequence[Any]) -> None:
        self.recorder = recorder
        n = len(recorder.signals)
        self.members: list[tuple[Any, list[int]]] = []
        for comp in components:
            columns = [j for j, (c, _) in enumerate(recorder.signals) if c == comp.name]
            comp.record_events([comp.variable(recorder.signals[j][1]).name for j in columns])
            self.members.append((comp, columns))
        self._start = [None] * n    # the values at the step's start
        self._pending: list[tuple[float, int, list, list | None]] = []   # events after the current base step
        self._row = [None] * n

    def close(self) -> None:
        """No more rows kept by the components (after the run)."""
        for comp, _ in self.members:
            try:
                comp.record_events(None)
            except CosimError:
                pass    # an isolated component whose worker died: it is freed next, nothing left to stop

    def around(self, step: Callable[[int], Any], t0: float, h: float, every: int) -> Callable[[int], None]:
        """`step(k)` of a fixed-step loop, with the rows of the events in the step written after it."""
        save, write = self.save, self.write

        def step_with_event_rows(k: int) -> None:
            save()
            step(k)
            write(t0 + (k + 1) * h, (k + 1) % every == 0)
        return step_with_event_rows

    def save(self) -> None:
        """Before a step: the values at its start."""
        self.recorder.values_into(self._start)

    def write(self, t_end: float, recorded: bool) -> None:
        """After a step ending at t_end (its row recorded or not): the rows of its events, in time order. A
        component with step_multiplier > 1 steps ahead of the base step: the rows of its later events wait for the
        base step they fall in."""
        events = self._pending
        for m, (comp, _) in enumerate(self.members):
            rows = comp.take_event_rows()
            if rows:
                events = events + [(t, m, before, after) for t, before, after in rows]
        if not events:
            return
        events.sort(key=lambda e: e[0])     # stable: at one instant, in the components' order
        late = t_end + same_instant_tolerance(t_end)
        self._pending = [e for e in events if e[0] > late]
        events = [e for e in events if e[0] <= late]
        row, write_row, now = self._row, self.recorder.write_row, None
        for t, m, before, after in events:
            on_end = abs(t - t_end) <= same_instant_tolerance(t_end)
            if on_end and now is None:
                now = [None] * len(row)
                self.recorder.values_into(now)
            row[:] = now if on_end else self._start
            t = t_end if on_end else t
            columns = self.members[m][1]
            for q, j in enumerate(columns):
                row[j] = before[q]
            write_row(t, row)
            if after is not None and not (on_end and recorded):   # None: the FMU ended the run at the event
                for q, j in enumerate(columns):
                    row[j] = after[q]
                write_row(t, row)
