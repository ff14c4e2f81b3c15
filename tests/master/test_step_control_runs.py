"""Step control through the rest of the engine: failures name the time and keep the rows before, a component that
ends the run, Simulation step by step, [output] every, and the scenario key."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.core.python_component import PythonComponent
from cosim.core.step_control_settings import StepControl
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from cosim.master.simulation import Simulation
from pycomps import Faulty


class Oscillator(PythonComponent):
    """y = sin(w t), exact at each communication point: the error estimate has something to follow."""

    def __init__(self, name: str = "osc") -> None:
        super().__init__(name)
        self.declare("y", "output", 0.0)
        self.declare("w", "parameter", 2 * math.pi)

    def do_step(self, t: float, h: float) -> None:
        self.y = math.sin(self.w * (t + h))


class Follower(PythonComponent):
    def __init__(self, name: str = "f") -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)

    def do_step(self, t: float, h: float) -> None:
        self.y = self.u


def system(*extra: PythonComponent) -> System:
    s = System()
    s.add(Oscillator())
    s.add(Follower())
    s.connect("osc.y", "f.u")
    for c in extra:
        s.add(c)
    return s


CONTROL = StepControl(tolerance=1e-2, min_step=1e-5, max_step=0.1)


def test_steps_follow_the_rate_of_change() -> None:
    """|sin(t + h) - sin(t)| <= tol (1 + 1): the steps are short where the sine is steep, long at its peaks."""
    ex = Execution(system(), Experiment(stop=1.0, step=1e-3, step_control=CONTROL))
    df = ex.run()
    t, y = df["time"].to_numpy(), df["osc.y"].to_numpy()
    assert (np.abs(np.diff(y)) <= 2 * 1e-2 * (1 + 1e-9)).all()
    h = np.diff(t)
    steep, flat = h[np.abs(np.cos(2 * np.pi * t[:-1])) > 0.9], h[np.abs(np.cos(2 * np.pi * t[:-1])) < 0.2]
    assert flat.mean() > 3 * steep.mean()


def test_a_failure_names_the_time_and_keeps_the_rows(tmp_path) -> None:
    faulty = Faulty("bad")
    faulty.fail_time = 0.5
    csv = tmp_path / "run.csv"
    ex = Execution(system(faulty), Experiment(stop=1.0, step=1e-3, step_control=CONTROL), csv=csv)
    with pytest.raises(ComponentError, match=r"'bad' raised RuntimeError: the model diverged at t = 0\.\d+ s "
                                             r"\(step control"):
        ex.execute()
    times = [float(line.split(",")[0]) for line in csv.read_text().splitlines()[1:]]
    assert len(times) == ex.algorithm.loop.accepted + 1
    assert 0.4 < times[-1] <= 0.5


def test_a_component_that_ends_the_run(build_test_fmu) -> None:
    s = system()
    s.add(FMUComponent("stop", build_test_fmu("stopper"), parameters={"t_stop": 0.3}))
    ex = Execution(s, Experiment(stop=1.0, step=1e-3, step_control=CONTROL))
    df = ex.run()
    assert ex.result.terminated[0] == "stop"
    assert 0.3 <= df["time"].iloc[-1] < 0.4 and df["time"].iloc[-1] == ex.result.terminated[1]
    assert any("asked to end the simulation" in n for n in ex.result.notes)


def test_simulation_step_by_step_stops_at_the_times_asked() -> None:
    with Simulation(Execution(system(), Experiment(stop=1.0, step=1e-3, step_control=CONTROL))) as sim:
        sim.advance_to(0.37)
        assert sim.time == pytest.approx(0.37, abs=1e-12)
        assert sim.get("osc.y") == pytest.approx(math.sin(2 * math.pi * 0.37), abs=1e-12)
        sim.run()
        df = sim.results()
    assert np.isclose(df["time"], 0.37, rtol=0, atol=1e-12).sum() == 1
    assert df["time"].iloc[-1] == 1.0


def test_output_every_keeps_the_last_row() -> None:
    full = Execution(system(), Experiment(stop=1.0, step=1e-3, step_control=CONTROL))
    every = Execution(system(), Experiment(stop=1.0, step=1e-3, step_control=CONTROL), every=3)
    a, b = full.run(), every.run()
    assert b["time"].iloc[-1] == 1.0
    np.testing.assert_array_equal(b["time"].to_numpy()[1:-1], a["time"].to_numpy()[3::3][:len(b) - 2])


def test_scenario_key(tmp_path) -> None:
    from cosim.formats.load import load_scenario

    path = tmp_path / "s.toml"
    path.write_text(f"""
connections = ["osc.y -> f.u"]
[experiment]
stop = 1.0
step = 1e-3
[experiment.step_control]
tolerance = 1e-2
min_step = 1e-5
max_step = 0.1
[components.osc]
class = "{__file__}:Oscillator"
[components.f]
class = "{__file__}:Follower"
""")
    sc = load_scenario(path)
    assert sc.experiment.step_control == CONTROL
    df = sc.execution(csv=False).run()
    reference = Execution(system(), Experiment(stop=1.0, step=1e-3, step_control=CONTROL)).run()
    np.testing.assert_array_equal(df.to_numpy(), reference.to_numpy())


def test_refuses_iterative_coupling() -> None:
    """[experiment.coupling] iterate = true inside a controlled step is refused by name."""
    from cosim.core.coupling_settings import Coupling
    from cosim.core.errors import ConfigError

    exp = Experiment(stop=1.0, step=1e-3, step_control=CONTROL, coupling=Coupling(iterate=True))
    with pytest.raises(ConfigError, match=r"step_control\] and \[experiment.coupling\] iterate = true cannot be "
                                          "combined"):
        Execution(system(), exp).validate()
    Execution(system(), Experiment(stop=1.0, step=1e-3, step_control=CONTROL,
                         coupling=Coupling(iterate=False))).validate()
