"""A component that kills its process (as a crashing native FMU would) when `crash` is set."""
from __future__ import annotations

import os

from cosim.core.python_component import PythonComponent


class Crashy(PythonComponent):
    """y = gain * t; with crash = 1 the process exits abruptly in the first step."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("gain", "parameter", 1.0)
        self.declare("crash", "parameter", 0)
        self.declare("y", "output", 0.0)

    def do_step(self, t: float, h: float) -> None:
        if self.crash:
            os._exit(3)
        self.y = self.gain * (t + h)
