"""The interface of a master algorithm, as an Execution (execution.py) drives it; after libcosim's
`cosim::algorithm`, which the execution is handed and which owns the initialisation and the step."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from cosim.core.errors import SimulationTerminated
from cosim.master.failures import StepFailures
from cosim.master.plan import StepPlan


class Algorithm:
    """A master algorithm: how the components are initialised and what one step does. The Execution keeps the time,
    the observers, the manipulators and the loop around the steps; it calls, in this order:

    1. initialize(observed, debug), once, after every component has entered initialisation mode (in `order`): hand
       the connected values on, exit each component's initialisation, build the step (`debug`: the interpreted
       one), with readers for the signals `observed` (their values then in `slots`).
    2. start(), once, after the changes the manipulators make at the start time: read the values at the start.
    3. with `variable_step` False, step(k) for each base step k from t0 + k h to t0 + (k + 1) h; with it True,
       do_step(t, t_max), which takes one accepted step from t, not past t_max, and returns its end time.
       A component's request to end the run lands in `terminations`; the Execution then ends the loop.
    4. finish(), once, also after a failure, before the components are freed.

    `python_only` says why the native kernel cannot run the step (None: it may run `step_plan`)."""

    order: list[str]
    notes: list[str]
    slots: dict[tuple[str, str], tuple[Any, int]]
    terminations: list[SimulationTerminated]
    step_plan: StepPlan | None
    failures: StepFailures | None
    variable_step = False
    python_only: str | None = None
    events: Any = None      # the step in pieces between FMI 3.0 events (event mode), None without

    def initialize(self, observed: Sequence[tuple[str, str]] = (), debug: bool = False) -> None:
        raise NotImplementedError

    def start(self) -> None:
        raise NotImplementedError

    def step(self, k: int) -> None:
        raise NotImplementedError

    def do_step(self, t: float, t_max: float) -> float:
        raise NotImplementedError

    def finish(self) -> None:
        """Release what the algorithm holds (saved states), add its notes."""
