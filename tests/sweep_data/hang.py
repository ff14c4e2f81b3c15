"""A component whose step never returns (as a stuck model would) from time `at` on, when `hang` is set."""
from __future__ import annotations

import ctypes
import signal

from cosim.core.python_component import PythonComponent


class Hang(PythonComponent):
    """y = gain * t. hang = 1: from t >= at, do_step spins forever in Python; hang = 2: it blocks in a C call
    that holds the GIL with SIGALRM blocked, so no Python code runs again (like a call stuck in a native FMU)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("gain", "parameter", 1.0)
        self.declare("hang", "parameter", 0)
        self.declare("at", "parameter", 0.05)
        self.declare("y", "output", 0.0)

    def do_step(self, t: float, h: float) -> None:
        if self.hang and t >= self.at - 1e-12:
            if self.hang == 2:
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
                libc = ctypes.PyDLL(None)          # PyDLL: the call keeps the GIL
                while True:
                    libc.sleep(1000)
            while True:
                pass
        self.y = self.gain * (t + h)
