"""Running a system or scenario: simulate(system, ...) and (part A) the step-by-step Simulation."""
from __future__ import annotations

from collections.abc import Sequence

from cosim.core.experiment import Experiment
from cosim.core.system import System


def simulate(system: System, start: float = 0.0, stop: float = 1.0, step: float = 1e-3,
             algorithm: str = "gauss-seidel", record: Sequence[str] | None = None, **options):
    """Run the system and return the recorded signals as a pandas DataFrame (see cosim.master.execution.Execution)."""
    from cosim.master.execution import Execution

    exp = Experiment(start=start, stop=stop, step=step, algorithm=algorithm,
                     input_approximation=options.pop("input_approximation", "zoh"),
                     strict_fixed_step=options.pop("strict_fixed_step", False))
    return Execution(system, exp, record=record, **options).run()
