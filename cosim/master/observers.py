"""Observers: told when a run starts, before and after every base step and when it ends. The recorder
(recorder.py) is one; users add their own with Execution(observers=[...]) or Simulation(observers=[...]).

An observer sees the run through a RunView: the experiment, the values by signal, the time of the values it
reads, a note for the run's summary; not the Execution, its algorithm or its other observers."""
from __future__ import annotations

from typing import Any, Callable

from cosim.core.errors import ComponentError, CosimError
from cosim.core.experiment import Experiment
from cosim.core.system import System, parse_signal
from cosim.core.variables import Variable

Signal = str | tuple[str, str]      # "component.variable" or (component, variable)


class RunView:
    """What an observer sees of a run (given to Observer.start).

    `experiment`: the run's time grid and settings. get(signal): the current value. variable(signal): its
    declaration (type, unit, ...). slot(signal): where the step leaves the value, (buffer, index), or None (read
    it with get), for an observer that reads the same values every step. time_after(k): the time of the values
    after step k (the variable-step loop's current time with step control). note(text): a line for the run's
    summary."""

    def __init__(self, experiment: Experiment, system: System, slots: dict[tuple[str, str], tuple[Any, int]],
                 time_after: Callable[[int], float], notes: list[str]) -> None:
        self.experiment = experiment
        self._system = system
        self._slots = slots
        self._notes = notes
        self.time_after = time_after

    def _pair(self, signal: Signal) -> tuple[str, str]:
        if isinstance(signal, tuple):
            return signal
        return parse_signal(signal, "", self._system.members)

    def variable(self, signal: Signal) -> Variable:
        c, v = self._pair(signal)
        return self._system.component(c).variable(v)

    def slot(self, signal: Signal) -> tuple[Any, int] | None:
        return self._slots.get(self._pair(signal))

    def get(self, signal: Signal) -> Any:
        c, v = self._pair(signal)
        slot = self._slots.get((c, v))
        if slot is not None:
            return slot[0][slot[1]]
        comp = self._system.component(c)
        try:
            return comp.get([comp.variable(v).name])[0]
        except CosimError:
            raise
        except Exception as exc:
            raise ComponentError(f"component {c!r}: reading {v!r} raised {type(exc).__name__}: {exc}",
                                 component=c) from exc

    def note(self, text: str) -> None:
        self._notes.append(text)


class Observer:
    """Base class: override what you need.

    Call order: start(view) once after initialisation (values at t0 readable through the RunView); for each base
    step k: before_step(k), the step, after_step(k) (values at t0 + (k + 1) h); finish() once, also after a
    failure. Only the events a subclass overrides are called, so a step event costs nothing unless used;
    they run every base step, so keep them cheap. (`observe(k)`, the old name of after_step, still works.)"""

    def start(self, view: RunView) -> None:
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
