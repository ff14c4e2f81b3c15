"""The settings of step-size control ([experiment.step_control]): what the master's variable-step loop
(cosim/master/step_control.py) is asked to do, checked before anything runs."""
from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.core.errors import ConfigError, did_you_mean

METHODS = ("error", "energy")


@dataclass(frozen=True, slots=True)
class StepControl:
    """Variable communication steps between min_step and max_step, chosen so that the error estimate of
    `method` stays below `tolerance` (see cosim/master/step_control.py for the estimators and the controller).

    `bonds` (method "energy"): power bonds as (effort output, flow output) pairs of signals "component.variable",
    such as ("plant.F_rod", "shank.xc_dot"): the first component's output times its input from the second is the
    power leaving it, the second's output times its input from the first the power entering the other side."""

    tolerance: float = 1e-4
    min_step: float = 1e-6
    max_step: float = 1e-2
    method: str = "error"
    bonds: tuple[tuple[str, str], ...] = ()

    def check(self, where: str = "experiment: step_control: ") -> None:
        for key in ("tolerance", "min_step", "max_step"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not (math.isfinite(value)
                                                                                      and value > 0):
                raise ConfigError(f"{where}{key} must be a positive number, not {value!r}")
        if self.min_step > self.max_step:
            raise ConfigError(f"{where}min_step ({self.min_step!r} s) must not exceed max_step ({self.max_step!r} s)")
        if self.method not in METHODS:
            raise ConfigError(f"{where}method {self.method!r} is not 'error' or 'energy'"
                              f"{did_you_mean(str(self.method), METHODS)}")
        for i, bond in enumerate(self.bonds):
            if (not isinstance(bond, tuple) or len(bond) != 2
                    or not all(isinstance(s, str) and "." in s for s in bond)):
                raise ConfigError(f"{where}bonds[{i}] must be a pair [\"a.effort\", \"b.flow\"] of outputs "
                                  f"(such as [\"plant.F_rod\", \"shank.xc_dot\"]), not {bond!r}")
        if self.method == "energy" and not self.bonds:
            raise ConfigError(f"{where}method = 'energy' needs bonds = [[\"a.effort\", \"b.flow\"], ...]: the "
                              "power bonds whose energy residual drives the step")
        if self.method == "error" and self.bonds:
            raise ConfigError(f"{where}bonds are used by method = 'energy' only; with method = 'error' every "
                              "continuous coupling signal is judged: drop bonds or set method = 'energy'")
