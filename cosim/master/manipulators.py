"""Manipulators: changes of inputs and parameters between base steps. ScheduledChanges (the scenario's
[[events]]: timed sets and ramps) is one; users add their own with Execution(manipulators=[...]) or
Simulation(manipulators=[...])."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.system import System, parse_signal
from cosim.core.variables import BadValue, convert


class Manipulator:
    """Changes inputs or parameters between steps.

    Call order: start(execution) once, after initialisation; before_step(0) once, before the values at the
    start time are read; then the loop asks next_step(k), the first base step >= k at which it acts (None:
    never again), and calls before_step(j) before base step j > 0 when j is that step; finish() once at
    the end, also after a failure. Steps with no manipulator due run in
    chunks without calls into Python."""

    def start(self, execution: Any) -> None:
        """Called once after initialisation."""

    def next_step(self, k: int) -> int | None:
        """The first base step >= k at which before_step must run, or None."""
        return None

    def before_step(self, k: int) -> None:
        """Change values before base step k (from t0 + k h)."""

    def finish(self) -> None:
        """Called once at the end, after success or failure."""


@dataclass
class Event:
    """At `time`, set each signal to its value; with `duration` > 0, ramp linearly to it instead."""

    time: float
    values: dict[str, Any]
    duration: float = 0.0
    where: str = "events"


@dataclass
class _Action:
    k: int
    comp: Any
    var: str
    target: Any
    k_end: int
    start_value: float | None = None


@dataclass
class ScheduledChanges(Manipulator):
    """The scenario's events as a manipulator: sets at a step, ramps over several."""

    events: list[Event] = field(default_factory=list)

    def start(self, execution: Any) -> None:
        exp = execution.experiment
        self.check(execution.system, exp.start, exp.step, exp.n_steps)

    def check(self, system: System, start: float, step: float, n_steps: int) -> None:
        """Check the events against the system (an error names the event) and schedule them."""
        driven = system.driven_inputs()
        self._pending: list[_Action] = []
        self._ramps: list[_Action] = []
        for ev in self.events:
            k = _grid_index(ev.time, start, step, f"{ev.where}: time")
            if not 0 <= k <= n_steps:
                raise ConfigError(f"{ev.where}: time {ev.time!r} s is outside the experiment "
                                  f"[{start!r}, {start + n_steps * step!r}] s")
            k_end = k
            if ev.duration:
                if ev.duration < 0:
                    raise ConfigError(f"{ev.where}: duration must be >= 0, not {ev.duration!r}")
                k_end = k + _grid_index(ev.duration, 0.0, step, f"{ev.where}: duration")
            for signal, value in ev.values.items():
                cname, vname = parse_signal(signal, f"{ev.where}: ")
                comp = system.component(cname, f"{ev.where}: ")
                try:
                    var = comp.variable(vname)
                except ConfigError as exc:
                    raise ConfigError(f"{ev.where}: {exc}") from None
                if ev.duration and var.kind != "float":
                    raise ConfigError(f"{ev.where}: {signal} is {var.type}; only Float64 and Float32 (Real) "
                                      "variables can be ramped")
                value = run_time_value(signal, var, value, (cname, vname) in driven, f"{ev.where}: ")
                self._pending.append(_Action(k, comp, vname, value, k_end))
        self._pending.sort(key=lambda a: a.k)

    bind = check   # the old name

    def next_step(self, k: int) -> int | None:
        if self._ramps:
            return k
        return self._pending[0].k if self._pending else None

    def before_step(self, k: int) -> None:
        self.apply(k)

    def apply(self, k: int) -> None:
        """Apply everything due before base step k (ramps advance one step at a time)."""
        while self._pending and self._pending[0].k <= k:
            a = self._pending.pop(0)
            if a.k_end > a.k:
                a.start_value = float(a.comp.get([a.var])[0])
                self._ramps.append(a)
            else:
                a.comp.set({a.var: a.target})
        for r in list(self._ramps):
            frac = min(1.0, (k - r.k) / (r.k_end - r.k))
            r.comp.set({r.var: r.start_value + (float(r.target) - r.start_value) * frac})
            if frac >= 1.0:
                self._ramps.remove(r)


def run_time_value(signal: str, var: Any, value: Any, driven: bool, where: str) -> Any:
    """`value` converted for `var`, if `signal` may change during a run (an event, Simulation.set): an input no
    connection drives, or a tunable parameter."""
    if driven:
        raise ConfigError(f"{where}{signal} is driven by a connection; only unconnected inputs and tunable "
                          "parameters can change during a run")
    if not var.settable("running"):
        raise ConfigError(f"{where}{signal} is a {var.variability} {var.causality}; only inputs and tunable "
                          "parameters can change during a run")
    try:
        return convert(value, var)
    except BadValue as exc:
        raise ConfigError(f"{where}{signal.partition('.')[0]}.{exc}") from None


def _grid_index(t: float, start: float, step: float, where: str) -> int:
    if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t):
        raise ConfigError(f"{where} must be a number of seconds, not {t!r}")
    n = (t - start) / step
    k = round(n)
    if abs(n - k) > 1e-6:
        raise ConfigError(f"{where} {t!r} s does not fall on the step grid (step {step!r} s); "
                          f"use {start + k * step!r}")
    return k
