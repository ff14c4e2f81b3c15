"""Python components for the algebraic-loop tests of iterative coupling (tests/master/test_coupling.py).

Two Affine components connected both ways form an algebraic loop with direct feedthrough, y1 = a u1 + b(t),
y2 = c u2 + d, whose exact solution at every instant is y1 = (a d + b) / (1 - a c), y2 = c y1 + d.
"""
from __future__ import annotations

import math

from cosim.core.component import Capabilities
from cosim.core.python_component import PythonComponent


class Affine(PythonComponent):
    """y = a u + v + b + amplitude sin(omega t), valid at the end of each step (output after do_step from t: t + h)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("v", "input", 0.0)
        self.declare("y", "output", 0.0)
        self.declare("a", "parameter", 0.5)
        self.declare("b", "parameter", 0.0)
        self.declare("amplitude", "parameter", 0.0)
        self.declare("omega", "parameter", 3.0)
        self.steps = 0

    def _y(self, t: float) -> float:
        return self.a * self.u + self.v + self.b + self.amplitude * math.sin(self.omega * t)

    def exit_initialization(self) -> None:
        self.y = self._y(0.0)

    def do_step(self, t: float, h: float) -> None:
        self.steps += 1
        self.y = self._y(t + h)


class StatelessAffine(Affine):
    """An Affine that cannot save its state (as an FMU with canGetAndSetFMUstate = false)."""

    capabilities = Capabilities(can_get_set_state=False)


class Held(PythonComponent):
    """Ignores its input and holds y = value: a loop through it is consistent at every step."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)
        self.declare("value", "parameter", 1.0)

    def exit_initialization(self) -> None:
        self.y = self.value

    def do_step(self, t: float, h: float) -> None:
        self.y = self.value


class Replay(PythonComponent):
    """y at the end of step k is values[k + 1]: plays back a recorded input sequence (zero-order hold)."""

    def __init__(self, name: str, values, step: float) -> None:
        super().__init__(name)
        self.declare("y", "output", float(values[0]))
        self.values, self.h = [float(v) for v in values], step

    def do_step(self, t: float, h: float) -> None:
        self.y = self.values[round((t + h) / self.h)]
