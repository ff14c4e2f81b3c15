"""A checkpoint restores FMU and Python components with the plan's buffers exactly: after restore, the same
steps give the same values, bit for bit, as the first time."""
from __future__ import annotations

import math

import pytest

from cosim.core.component import Capabilities
from cosim.core.errors import ConfigError
from cosim.core.experiment import Experiment
from cosim.core.python_component import PythonComponent
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.checkpoint import Checkpoint, refuse_without_state
from cosim.master.execution import Execution
from fmus.build import builtin_fmu


class Sine(PythonComponent):
    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "output", 0.0)
        self.steps = 0

    def do_step(self, t: float, h: float) -> None:
        self.steps += 1
        self.u = 2e-3 * math.sin(4 * math.pi * (t + h))


class Stateless(Sine):
    capabilities = Capabilities(can_get_set_state=False)


def _execution(version: str, command: PythonComponent) -> Execution:
    system = System()
    system.add(command)
    system.add(FMUComponent("valve", builtin_fmu("hydraulic_servo", version)))
    system.add(FMUComponent("shank", builtin_fmu("shank", version)))
    system.connect("command.u", "valve.u")
    system.connect("valve.F_rod", "shank.F_cyl")
    system.connect("shank.xc_dot", "valve.xc_dot")
    return Execution(system, Experiment(stop=0.1, step=1e-3), record=["valve.F_L", "shank.phi"])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_restore_repeats_the_same_steps(version: str) -> None:
    command = Sine("command")
    ex = _execution(version, command)
    ex.initialize()
    try:
        ex.run_steps(20)
        plan = ex.algorithm.step_plan
        cp = Checkpoint(plan)
        cp.save()
        slots = [plan.slots[("valve", "F_L")], plan.slots[("shank", "phi")]]

        def ten_steps() -> list[list[float]]:
            out = []
            for k in range(20, 30):
                ex.algorithm.step(k)
                out.append([b[i] for b, i in slots])
            return out

        first = ten_steps()
        assert command.steps == 30
        cp.restore()
        assert command.steps == 20
        assert ten_steps() == first
        cp.save()       # frees the states taken first
        cp.restore()
        assert ten_steps() != first
        cp.free()
    finally:
        ex.finish()


def test_refusal_names_the_component() -> None:
    ex = _execution("2.0", Stateless("command"))
    ex.initialize()
    try:
        with pytest.raises(ConfigError, match=r"iterative coupling needs .*'command' cannot"):
            refuse_without_state(ex.algorithm.step_plan, ["command", "valve"], "iterative coupling")
        refuse_without_state(ex.algorithm.step_plan, ["valve", "shank"], "iterative coupling")
    finally:
        ex.finish()
