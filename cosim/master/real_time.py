"""Real-time pacing: an observer that holds each macro step back until the wall clock reaches its simulated time
(divided by the factor), and counts the steps that came too late instead of hiding them."""
from __future__ import annotations

import time as _time
from cosim.master.observers import Observer, RunView


class RealTimePacer(Observer):
    """After each step, wait until wall time - wall time at the start >= (t - t0) / factor.

    A step that ends after its due time is late; the pacer does not skip or shorten anything to catch up
    (later steps run unpaced until the clock is met again) and its note says how many steps were late and by
    how much at most. With step control the simulated time is the variable-step loop's."""

    def __init__(self, factor: float = 1.0) -> None:
        self.factor = float(factor)
        self.steps = 0
        self.late = 0
        self.worst = 0.0
        self._view: RunView | None = None
        self._wall0 = 0.0

    def start(self, view: RunView) -> None:
        self._view = view
        self._time_after = view.time_after
        self._t0 = float(view.experiment.start)
        self._wall0 = _time.perf_counter()

    def after_step(self, k: int) -> None:
        t = self._time_after(k)
        due = self._wall0 + (t - self._t0) / self.factor
        now = _time.perf_counter()
        self.steps += 1
        if now < due:
            _time.sleep(due - now)
        elif now > due:
            self.late += 1
            self.worst = max(self.worst, now - due)

    def note(self) -> str:
        pace = "real time" if self.factor == 1.0 else f"{self.factor:g}x real time"
        if not self.late:
            return f"paced at {pace}: no step of {self.steps} was late"
        return (f"paced at {pace}: {self.late} of {self.steps} steps were late, by up to "
                f"{self.worst * 1e3:.3g} ms (the run does not skip steps to catch up)")

    def finish(self) -> None:
        if self._view is not None and self.steps:
            self._view.note(self.note())
        self._view = None
