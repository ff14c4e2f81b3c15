"""FMI 3.0 co-simulation in event mode (hasEventMode): the FMU is instantiated with eventModeUsed = true and
returns from fmi3DoStep with eventHandlingNeeded where it has an event (early, at the event, with
earlyReturnAllowed = true); the master then runs the event iteration with every FMU in event mode
(cosim.master.events). This mixin of FMUComponent holds the flags and the calls; what the FMU reported in its
last step is `event_pending` and `reached`.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from cosim.core.component import EarlyReturns
from cosim.core.errors import ComponentError, ConfigError, did_you_mean

MAX_EVENT_ITERATIONS = 100


def give_ticks(comp: Any, ticks: Mapping[str, Sequence[float]], where: str) -> None:
    """A component's `ticks = { clock = [...] }`: the times the master ticks these triggered input clocks
    (cosim.core.clocks reads comp.clock_ticks)."""
    triggered = [v.name for v in comp.variables.values() if v.kind == "clock" and v.causality == "input"
                 and v.extra.get("interval_variability") == "triggered"]
    for name in ticks:
        if name not in triggered:
            var = comp.variables.get(name)
            article = "an" if var is not None and var.causality[0] in "aeiou" else "a"
            what = (f"has no variable by that name{did_you_mean(name, triggered)}" if var is None else
                    f"is {article} {var.causality} {var.kind}"
                    + (f" with intervalVariability {var.extra.get('interval_variability')}" if var.kind == "clock"
                       else ""))
            raise ConfigError(f"{where}: ticks.{name}: the master ticks triggered input clocks only; {name!r} {what} "
                              + (f"(triggered input clocks: {', '.join(triggered)})" if triggered else
                                 f"({comp.name!r} has no triggered input clock)"))
    comp.clock_ticks = {name: sorted(times) for name, times in ticks.items()}


class WithoutEventMode:
    """For the wrappers (map, isolate = true): an FMU reached through one runs without event mode, said so."""

    has_event_mode = False
    returns_early_on_request = False
    event_mode = False
    early_return = False
    early_returns = None
    fired = None

    def use_event_mode(self, early_return: bool) -> None:
        raise ConfigError(f"component {self.name!r}: event_mode = true needs an FMI 3.0 co-simulation FMU with "
                          "hasEventMode loaded in process, not through map or isolate = true")


class EventMode:
    """Event mode of an FMI 3.0 co-simulation FMU (see the module docstring)."""

    event_mode = False        # instantiated with eventModeUsed = true
    early_return = False      # ... and earlyReturnAllowed = true
    event_pending = False     # the last step reported eventHandlingNeeded
    reached = 0.0             # where the last step ended (lastSuccessfulTime after an early return)
    next_event_time = math.inf   # the time event announced by the last fmi3UpdateDiscreteStates
    early_returns: EarlyReturns | None = None   # the master's, once it steps this FMU in pieces (cosim.master.events)
    fired: list[tuple[float, Any, str]] | None = None   # a scheduled-execution FMU's ticks (SEComponent)

    @property
    def has_event_mode(self) -> bool:
        """The FMU declares hasEventMode (FMI 3.0 co-simulation)."""
        cs = getattr(self.model_description, "coSimulation", None)
        return self.interface == "co-simulation" and self.is_fmi3 and bool(getattr(cs, "hasEventMode", False))

    @property
    def returns_early_on_request(self) -> bool:
        """The FMU can be asked to return early at an intermediate update (providesIntermediateUpdate and
        canReturnEarlyAfterIntermediateUpdate)."""
        cs = getattr(self.model_description, "coSimulation", None)
        return bool(getattr(cs, "providesIntermediateUpdate", False) and
                    getattr(cs, "canReturnEarlyAfterIntermediateUpdate", False))

    def use_event_mode(self, early_return: bool) -> None:
        """Instantiate with eventModeUsed = true (and earlyReturnAllowed = early_return); before instantiate."""
        if not self.has_event_mode:
            why = ("it is FMI 2.0" if not self.is_fmi3 else "it is not co-simulation" if self.interface != "co-simulation"
                   else "its CoSimulation element declares hasEventMode = false")
            raise ConfigError(f"component {self.name!r}: event_mode = true needs an FMI 3.0 co-simulation FMU with "
                              f"hasEventMode = true; {str(self.path)!r} has no event mode ({why})")
        self.event_mode, self.early_return = True, early_return

    def _instantiate_arguments(self) -> dict:
        """eventModeUsed, earlyReturnAllowed and, where the FMU can return early at an intermediate update, the
        master's intermediateUpdate callback."""
        if not self.event_mode:
            return {}
        arguments = {"eventModeUsed": True, "earlyReturnAllowed": self.early_return}
        if self.early_return and self.returns_early_on_request:
            arguments["intermediateUpdate"] = self._intermediate_update
        return arguments

    def _intermediate_update(self, environment: Any, time: float, set_requested: bool, get_allowed: bool,
                             step_finished: bool, can_return_early: bool, requested: Any, when: Any) -> None:
        """fmi3IntermediateUpdateCallback: once another FMU returned early at t_e in this piece, ask this one to
        return early at t_e as well (it integrates up to t_e if it is not there yet), so it need not be rolled
        back and stepped again."""
        returns = self.early_returns
        if can_return_early and returns is not None and returns.time < math.inf:
            requested[0] = True
            when[0] = returns.time

    def exit_initialization(self) -> None:
        """fmi3ExitInitializationMode (fmi2...). An FMU with eventModeUsed is then in event mode: its event iteration
        at the start time (on its own: the connected values are handed on after it), then step mode."""
        self._call("exitInitializationMode")
        if self.event_mode:
            self.update_discrete_states()
            self.enter_step_mode()

    def stepper(self) -> Callable[[float, float], None]:
        """In event mode: do_step(t, h) through fmpy, keeping eventHandlingNeeded and where the step ended (a
        request to end the run raises SimulationTerminated at that time); else the fast stepper."""
        if not self.event_mode:
            return super().stepper()
        call = self._call

        def step(t: float, h: float) -> None:
            event, terminate, early, last = call("doStep", t, h, noSetFMUStatePriorToCurrentPoint=False)
            self.event_pending = bool(event)
            self.reached = float(last) if early else t + h
            if early and self.early_returns is not None:
                self.early_returns.time = min(self.early_returns.time, self.reached)
            if terminate:
                raise self.termination(self.reached)
        return step

    def enter_event_mode(self) -> None:
        self._call("enterEventMode")
        self.event_pending = False

    def update_discrete_states(self) -> bool:
        """fmi3UpdateDiscreteStates until the FMU needs no further pass; True when it asks to end the run. Keeps
        the next time event (next_event_time, inf when none)."""
        for _ in range(MAX_EVENT_ITERATIONS):
            again, terminate, _, _, defined, next_time = self._call("updateDiscreteStates")
            if terminate or not again:
                self.next_event_time = float(next_time) if defined else math.inf
                return bool(terminate)
        raise ComponentError(f"component {self.name!r}: fmi3UpdateDiscreteStates still asks for another pass "
                             f"(discreteStatesNeedUpdate) after {MAX_EVENT_ITERATIONS}; FMU log: {self.log_tail()}",
                             component=self.name)

    def enter_step_mode(self) -> None:
        self._call("enterStepMode")

    # clocks (in event mode) ---------------------------------------------------------------------------
    def _clock_vrs(self, names: Sequence[str]) -> list[int]:
        return [self.variable(n).vr for n in names]

    def tick(self, names: Sequence[str]) -> None:
        """fmi3SetClock: these input clocks tick now."""
        self._call("setClock", self._clock_vrs(names), [True] * len(names))

    def ticked(self, names: Sequence[str]) -> list[bool]:
        """fmi3GetClock: which of these output clocks ticked."""
        return [bool(x) for x in self._call("getClock", self._clock_vrs(names))]

    def intervals(self, names: Sequence[str]) -> list[tuple[float, int]]:
        """fmi3GetIntervalDecimal: each clock's interval (s) and qualifier (0 not yet known, 1 unchanged, 2 changed)."""
        from fmpy.fmi3 import fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference

        n = len(names)
        vrs, values, qualifiers = (fmi3ValueReference * n)(*self._clock_vrs(names)), (fmi3Float64 * n)(), \
            (fmi3IntervalQualifier * n)()
        self._call("getIntervalDecimal", vrs, values, qualifiers)
        return [(float(v), int(q)) for v, q in zip(values, qualifiers)]

    def shifts(self, names: Sequence[str]) -> list[float]:
        """fmi3GetShiftDecimal: each clock's first tick after the start (s)."""
        from fmpy.fmi3 import fmi3Float64, fmi3ValueReference

        n = len(names)
        vrs, values = (fmi3ValueReference * n)(*self._clock_vrs(names)), (fmi3Float64 * n)()
        self._call("getShiftDecimal", vrs, values)
        return list(values)
