"""What a step does when a component fails, shared by the interpreted and the compiled step."""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from cosim.core.errors import ComponentError, CosimError, SimulationTerminated
from cosim.core.system import Connection
from cosim.master.plan import StepPlan


def not_an_item(conn: Connection, items: Mapping[int, str], value: object) -> ComponentError:
    """The error for a value `conn` carries into an Enumeration that is none of its `items` (value: name)."""
    listed = ", ".join(f"{name} ({v})" for v, name in items.items())
    return ComponentError(f"connection {conn}: {value!r} is not a value of the Enumeration {conn.dst}.{conn.dst_var} "
                          f"(one of {listed})", component=conn.dst)


def lifecycle(comp: Any, method: str, *args: Any) -> None:
    """A lifecycle call into a component: whatever it raises becomes a ComponentError naming it (faults of the
    engine itself are not wrapped, so they reach the CLI as internal errors)."""
    try:
        getattr(comp, method)(*args)
    except (CosimError, KeyboardInterrupt):
        raise
    except Exception as exc:
        raise ComponentError(f"component {comp.name!r}: {method} raised {type(exc).__name__}: {exc}",
                             component=comp.name) from exc


class StepFailures:
    """Turns what a component raised or returned into the run's outcome. A request to end the run
    (SimulationTerminated) is noted in `terminations` and the step goes on for the others, so the last row is
    complete; anything else becomes a ComponentError naming the component."""

    def __init__(self, plan: StepPlan) -> None:
        self.plan = plan
        self.terminations: list[SimulationTerminated] = []

    def fail(self, i: int, exc: BaseException) -> None:
        name = self.plan.components[i].name
        if isinstance(exc, SimulationTerminated):
            exc.component = exc.component or name
            self.terminations.append(exc)
            return
        if isinstance(exc, CosimError):
            if isinstance(exc, ComponentError) and exc.component is None:
                exc.component = name
            raise exc
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise exc
        raise ComponentError(f"component {name!r} raised {type(exc).__name__}: {exc}", component=name) from exc

    def nonfinite(self, i: int) -> None:
        """The sum of component i's float outputs is not finite (the steps' one test per component): fail naming
        the variables that are not finite numbers, or return when none is (finite values whose sum overflows)."""
        c = self.plan.components[i]
        values = [(v, r.buffer[j]) for r in c.reads if r.checked for j, v in enumerate(r.names)]
        wrong = [f"{v} = {x!r}" for v, x in values if not isinstance(x, (int, float)) or isinstance(x, bool)]
        if wrong:
            raise ComponentError(f"component {c.name!r} produced a value that is not a number for a Float64/Float32 "
                                 f"output: {', '.join(wrong)}", component=c.name)
        bad = [f"{v} = {x!r}" for v, x in values if not math.isfinite(x)]
        if not bad:
            return
        raise ComponentError(f"component {c.name!r} produced a non-finite value: {', '.join(bad)}", component=c.name)
