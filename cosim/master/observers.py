"""Observers: told when a run starts, before and after every base step and when it ends. The recorder
(recorder.py) is one; users add their own with Execution(observers=[...]) or Simulation(observers=[...])."""
from __future__ import annotations

from typing import Any, Callable


class Observer:
    """Base class: override what you need.

    Call order: start(execution) once after initialisation (values at t0 readable); for each base step k:
    before_step(k), the step, after_step(k) (values at t0 + (k + 1) h); finish() once, also after a
    failure. Only the events a subclass overrides are called, so a step event costs nothing unless used;
    they run every base step, so keep them cheap. (`observe(k)`, the old name of after_step, still works.)"""

    def start(self, execution: Any) -> None:
        """Called once after initialisation; values at the start time are readable."""

    def before_step(self, k: int) -> None:
        """Called before base step k, with values at t0 + k h."""

    def after_step(self, k: int) -> None:
        """Called after base step k, with values at t0 + (k + 1) h."""

    def finish(self) -> None:
        """Called once at the end, after success or failure."""


def overrides(observer: Any, event: str) -> Callable[[int], None] | None:
    """The observer's bound `event` method if its class overrides Observer's (None: nothing to call)."""
    cls = type(observer)
    if getattr(cls, event, None) is not getattr(Observer, event):
        return getattr(observer, event)
    if event == "after_step" and "observe" in dir(cls):    # the old name of after_step
        return observer.observe
    return None
