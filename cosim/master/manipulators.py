"""Manipulators: timed changes of inputs and tunable parameters, applied between base steps."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.system import System, parse_signal
from cosim.core.variables import BadValue, convert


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
class ScheduledChanges:
    """Turns events into per-base-step actions; the execution asks for the next step that needs one."""

    events: list[Event] = field(default_factory=list)

    def bind(self, system: System, start: float, step: float, n_steps: int) -> None:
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
                if (cname, vname) in driven:
                    raise ConfigError(f"{ev.where}: {signal} is driven by a connection; an event can only change "
                                      "unconnected inputs and tunable parameters")
                if not var.tunable:
                    raise ConfigError(f"{ev.where}: {signal} is a {var.variability} {var.causality}; only inputs and "
                                      "tunable parameters can change during a run")
                if ev.duration and var.kind != "float":
                    raise ConfigError(f"{ev.where}: {signal} is {var.type}; only Float64 and Float32 (Real) "
                                      "variables can be ramped")
                try:
                    value = convert(value, var)
                except BadValue as exc:
                    raise ConfigError(f"{ev.where}: {cname}.{exc}") from None
                self._pending.append(_Action(k, comp, vname, value, k_end))
        self._pending.sort(key=lambda a: a.k)

    def next_step(self, k: int) -> int | None:
        """The first base-step index after `k` at which `apply` must run, or None."""
        if self._ramps:
            return k + 1
        return self._pending[0].k if self._pending else None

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


def _grid_index(t: float, start: float, step: float, where: str) -> int:
    if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t):
        raise ConfigError(f"{where} must be a number of seconds, not {t!r}")
    n = (t - start) / step
    k = round(n)
    if abs(n - k) > 1e-6:
        raise ConfigError(f"{where} {t!r} s does not fall on the step grid (step {step!r} s); "
                          f"use {start + k * step!r}")
    return k
