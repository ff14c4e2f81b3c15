"""The time grid and master settings of a run."""
from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.core.coupling_settings import Coupling
from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.step_control_settings import StepControl

ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_STEPS = 2 ** 53     # the step index k is exact in float64 (t = start + k * step) and in the kernel's int64
INPUT_APPROXIMATIONS = ("zoh", "linear")


@dataclass(frozen=True, slots=True)
class Experiment:
    """Time grid and master settings of a run."""

    start: float = 0.0
    stop: float = 1.0
    step: float = 1e-3
    algorithm: str = "gauss-seidel"
    input_approximation: str = "zoh"
    strict_fixed_step: bool = False   # a communication step that is no multiple of an FMU's fixedInternalStepSize is an error
    coupling: Coupling | None = None  # iterate the loops within each macro step (cosim.master.coupling)
    step_control: StepControl | None = None   # variable communication steps (cosim/master/step_control.py)
    real_time: float | None = None            # pace the run: simulated time runs FACTOR times as fast as the wall clock
    native: bool = True   # run the step plan in the native kernel where it can (cosim.master.native)
    event_mode: bool = False  # FMI 3.0 co-simulation FMUs with hasEventMode run in event mode (cosim.master.events)

    @property
    def n_steps(self) -> int:
        return round((self.stop - self.start) / self.step)

    def check(self, where: str = "experiment: ") -> None:
        for key in ("start", "stop", "step"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ConfigError(f"{where}{key} must be a finite number, not {value!r}")
        if self.step <= 0:
            raise ConfigError(f"{where}step must be positive, not {self.step!r}")
        if self.stop <= self.start:
            raise ConfigError(f"{where}stop ({self.stop!r}) must be after start ({self.start!r})")
        n = (self.stop - self.start) / self.step
        if not n <= MAX_STEPS:
            raise ConfigError(f"{where}stop - start = {self.stop - self.start!r} s in steps of {self.step!r} s is "
                              f"{n:.3g} steps, more than a run can count (at most 2**53 = {MAX_STEPS:.3g}, where "
                              "times k * step stay exact); choose a larger step or a shorter span")
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise ConfigError(f"{where}the span stop - start = {self.stop - self.start!r} s is not a whole multiple "
                              f"of step = {self.step!r} s ({n:.6g} steps); choose stop = "
                              f"{self.start + math.ceil(n) * self.step!r}")
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(f"{where}algorithm {self.algorithm!r} is not 'gauss-seidel' or 'jacobi'"
                              f"{did_you_mean(self.algorithm, ALGORITHMS)}")
        if not isinstance(self.event_mode, bool):
            raise ConfigError(f"{where}event_mode must be true or false, not {self.event_mode!r}")
        if self.input_approximation not in INPUT_APPROXIMATIONS:
            raise ConfigError(f"{where}input_approximation {self.input_approximation!r} is not 'zoh' or 'linear'")
        if self.coupling is not None:
            if not isinstance(self.coupling, Coupling):
                raise ConfigError(f"{where}coupling must be a Coupling, not {self.coupling!r}")
            self.coupling.check(f"{where}coupling: ")
        if self.step_control is not None:
            self.step_control.check(f"{where}step_control: ")
        if self.real_time is not None and (not isinstance(self.real_time, (int, float)) or isinstance(
                self.real_time, bool) or not (math.isfinite(self.real_time) and self.real_time > 0)):
            raise ConfigError(f"{where}real_time must be a positive factor (1.0 = real time, 2.0 = twice as fast), "
                              f"not {self.real_time!r}")
