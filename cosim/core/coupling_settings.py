"""[experiment.coupling]: iterate the macro step of loops until their coupled inputs are consistent."""
from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.core.errors import ConfigError, did_you_mean

ACCELERATIONS = ("none", "aitken", "iqn-ils")
ON_NONCONVERGENCE = ("fail", "warn")


@dataclass(frozen=True, slots=True)
class Coupling:
    """How the master iterates the components on loops within each macro step (cosim.master.coupling).

    `tolerance` applies to the change of every coupled input between two iterations, relative to its scale (the
    largest magnitude it has taken in the run so far). `acceleration`: "none" (plain fixed point), "aitken"
    (dynamic relaxation) or "iqn-ils" (interface quasi-Newton with least squares)."""

    iterate: bool = True
    max_iterations: int = 20
    tolerance: float = 1e-9
    acceleration: str = "aitken"
    on_nonconvergence: str = "fail"

    def check(self, where: str = "experiment.coupling: ") -> None:
        if not isinstance(self.iterate, bool):
            raise ConfigError(f"{where}iterate must be true or false, not {self.iterate!r}")
        n = self.max_iterations
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ConfigError(f"{where}max_iterations must be a whole number >= 1, not {n!r}")
        tol = self.tolerance
        if not isinstance(tol, (int, float)) or isinstance(tol, bool) or not math.isfinite(tol) or tol <= 0:
            raise ConfigError(f"{where}tolerance must be a positive number (a relative change, e.g. 1e-9), "
                              f"not {tol!r}")
        if self.acceleration not in ACCELERATIONS:
            raise ConfigError(f"{where}acceleration {self.acceleration!r} is not one of 'none', 'aitken', "
                              f"'iqn-ils'{did_you_mean(str(self.acceleration), ACCELERATIONS)}")
        if self.on_nonconvergence not in ON_NONCONVERGENCE:
            raise ConfigError(f"{where}on_nonconvergence {self.on_nonconvergence!r} is not 'fail' or 'warn'"
                              f"{did_you_mean(str(self.on_nonconvergence), ON_NONCONVERGENCE)}")
