"""Small Python components used by the engine tests (each with a closed-form discrete behaviour)."""
from __future__ import annotations

import math

from cosim.core.python_component import PythonComponent


class Constant(PythonComponent):
    """y = value (tunable)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("value", "parameter", 1.0)
        self.declare("y", "output", 0.0, unit="V")

    def exit_initialization(self) -> None:
        self.y = self.value

    def do_step(self, t: float, h: float) -> None:
        self.y = self.value


class ExactLag(PythonComponent):
    """First-order lag y' = (K u - y)/T, integrated exactly for an input held over the step."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0, unit="V")
        self.declare("y", "output", 0.0, unit="V")
        self.declare("T", "parameter", 1.0, unit="s")
        self.declare("K", "parameter", 1.0)
        self.declare("y0", "parameter", 0.0, unit="V")

    def exit_initialization(self) -> None:
        self.y = self.y0

    def do_step(self, t: float, h: float) -> None:
        a = math.exp(-h / self.T)
        self.y = self.K * self.u + (self.y - self.K * self.u) * a


class Integrator(PythonComponent):
    """y' = u, exact for a held input."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)
        self.declare("y0", "parameter", 0.0)

    def exit_initialization(self) -> None:
        self.y = self.y0

    def do_step(self, t: float, h: float) -> None:
        self.y += h * self.u


class Gain(PythonComponent):
    """y = k u, recomputed at each step from the input held over it."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)
        self.declare("k", "parameter", 1.0)

    def exit_initialization(self) -> None:
        self.y = self.k * self.u

    def do_step(self, t: float, h: float) -> None:
        self.y = self.k * self.u


class StepLog(PythonComponent):
    """Records the (t, h, u) of every call, to check multi-rate timing and input holding."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("calls", "output", 0.0)
        self.log: list[tuple[float, float, float]] = []

    def do_step(self, t: float, h: float) -> None:
        self.log.append((t, h, self.u))
        self.calls += 1.0


class Faulty(PythonComponent):
    """Raises, or outputs NaN, from `fail_time` on."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("y", "output", 0.0)
        self.declare("fail_time", "parameter", 0.5, unit="s")
        self.declare("mode", "parameter", 0, description="0: raise, 1: NaN, 2: Inf")

    def do_step(self, t: float, h: float) -> None:
        if t + h > self.fail_time + 1e-12:
            if self.mode == 0:
                raise RuntimeError("the model diverged")
            self.y = math.nan if self.mode == 1 else math.inf
        else:
            self.y = t + h


class Clock(PythonComponent):
    """y = t at the end of each step (for checking the time grid)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("y", "output", 0.0, unit="s")

    def do_step(self, t: float, h: float) -> None:
        self.y = t + h
