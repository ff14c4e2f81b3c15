"""Real-time pacing ([experiment] real_time, cosim run --real-time): lower bounds on the wall time, and late steps
counted and reported, never dropped. No upper bound on speed is asserted (the machine may be loaded)."""
from __future__ import annotations

import time

from cosim.core.experiment import Experiment
from cosim.core.python_component import PythonComponent
from cosim.core.step_control_settings import StepControl
from cosim.core.system import System
from cosim.master.execution import Execution
from cosim.master.real_time import RealTimePacer


class Ramp(PythonComponent):
    def __init__(self, name: str = "ramp", sleep: float = 0.0) -> None:
        super().__init__(name)
        self.declare("y", "output", 0.0)
        self.sleep = sleep

    def do_step(self, t: float, h: float) -> None:
        if self.sleep:
            time.sleep(self.sleep)
        self.y = t + h


def _run(factor: float, sleep: float = 0.0, stop: float = 0.2, **kw) -> tuple[Execution, float]:
    system = System()
    system.add(Ramp(sleep=sleep))
    ex = Execution(system, Experiment(stop=stop, step=1e-3, real_time=factor, **kw))
    wall = time.perf_counter()
    df = ex.run()
    assert df["ramp.y"].iloc[-1] == df["time"].iloc[-1]      # every step was taken
    return ex, time.perf_counter() - wall


def _pacer(ex: Execution) -> RealTimePacer:
    return next(o for o in ex.observers if isinstance(o, RealTimePacer))


def test_factor_one_takes_at_least_the_simulated_time() -> None:
    ex, wall = _run(1.0)
    assert wall >= 0.2
    assert _pacer(ex).steps == 200
    assert any(n.startswith("paced at real time:") for n in ex.result.notes)


def test_factor_four_takes_at_least_a_quarter() -> None:
    ex, wall = _run(4.0)
    assert wall >= 0.05
    assert any(n.startswith("paced at 4x real time:") for n in ex.result.notes)


def test_overruns_are_counted_and_summarised() -> None:
    """A component that sleeps 5 ms in every 1 ms step: every step is late, the last by about 80 ms."""
    ex, wall = _run(1.0, sleep=5e-3, stop=0.02)
    pacer = _pacer(ex)
    assert pacer.late == pacer.steps == 20
    assert pacer.worst >= 0.07
    note = next(n for n in ex.result.notes if n.startswith("paced at real time:"))
    assert "20 of 20 steps were late, by up to" in note and "does not skip steps" in note


def test_paced_with_step_control() -> None:
    ex, wall = _run(1.0, stop=0.2, step_control=StepControl(max_step=0.05))
    assert wall >= 0.2
    assert _pacer(ex).steps == ex.algorithm.loop.accepted
