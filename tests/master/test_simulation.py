"""Driving a run step by step (`cosim.Simulation`), and user observers and manipulators plugged into a run.

References: an uninterrupted run of the same scenario (stepping by hand changes nothing), the same change made by a
scheduled event, and an exact sum.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pycomps import Gain, Integrator

from cosim import Simulation, load_scenario, run_scenario
from cosim.core.errors import ConfigError
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.master.execution import Execution
from cosim.master.manipulators import Event, Manipulator
from cosim.master.observers import Observer
from paths import ROOT


@pytest.fixture
def path(tmp_path):
    """scenarios/paper_smc_2hz.toml, its CSV written into tmp_path instead of results/."""
    text = (ROOT / "scenarios" / "paper_smc_2hz.toml").read_text()
    text = text.replace('"../components/', f'"{(ROOT / "components").as_posix()}/')
    text = text.replace('csv = "../results/paper_smc_2hz.csv"', 'csv = "paper_smc_2hz.csv"')
    out = tmp_path / "paper_smc_2hz.toml"
    out.write_text(text)
    return out


def test_the_issue_example_runs_as_written(path):
    with Simulation(load_scenario(path)) as sim:
        sim.advance_to(0.5)
        force = sim.get("plant.F_L")
        sim.set("controller.K", 1e6)
        sim.step()
        df = sim.results()
        assert sim.time == pytest.approx(0.501, abs=1e-12)
    assert len(df) == 502 and df["time"].iloc[-1] == pytest.approx(0.501)
    assert force == df.loc[500, "plant.F_L"]              # the value at t = 0.5 s, as recorded
    whole = run_scenario(load_scenario(path, stop_time=0.501), csv=False)
    pd.testing.assert_frame_equal(df.iloc[:501], whole.iloc[:501])    # stepping by hand to 0.5 s changes nothing
    scheduled = load_scenario(path, stop_time=0.501)
    scheduled.events.append(Event(0.5, {"controller.K": 1e6}))
    pd.testing.assert_frame_equal(df, run_scenario(scheduled, csv=False))   # the set acts as an event at 0.5 s
    assert df["controller.u"].iloc[-1] != whole["controller.u"].iloc[-1]   # K was 5e6 (components/smc.toml)


def test_set_between_steps_is_the_same_as_a_scheduled_event(path):
    with Simulation(load_scenario(path)) as sim:
        sim.advance_to(0.3)
        sim.set("controller.K", 2e6)
        sim.advance_to(0.4)
        by_hand = sim.results()
    scenario = load_scenario(path, stop_time=0.4)
    scenario.events.append(Event(0.3, {"controller.K": 2e6}))
    scheduled = run_scenario(scenario, csv=False)
    pd.testing.assert_frame_equal(by_hand, scheduled)
    plain = run_scenario(load_scenario(path, stop_time=0.4), csv=False)
    assert not by_hand["controller.u"].equals(plain["controller.u"])   # the change did act


def test_bad_signals_and_times_are_clear_errors(path):
    with Simulation(load_scenario(path)) as sim:
        with pytest.raises(ConfigError, match="plant"):
            sim.get("plant.F_LL")
        with pytest.raises(ConfigError, match="F_L"):
            sim.set("plant.F_L", 1.0)                     # an output cannot be set
        with pytest.raises(ConfigError):
            sim.advance_to(4.0)                           # past the stop time (3 s)


class Events(Observer):
    """Keeps the order of the events it sees and the integrator's output after each step."""

    def __init__(self, watch: str | None = "i") -> None:
        self.watch = watch
        self.calls: list[tuple] = []
        self.y: list[float] = []

    def start(self, view) -> None:
        self.view = view
        self.calls.append(("start",))

    def before_step(self, k: int) -> None:
        self.calls.append(("before", k))

    def after_step(self, k: int) -> None:
        self.calls.append(("after", k))
        if self.watch:
            self.y.append(self.view.get(f"{self.watch}.y"))

    def finish(self) -> None:
        self.calls.append(("finish",))


class Push(Manipulator):
    """Sets the integrator's free input to `value` (twice it on odd steps) from base step `k0` on, at every step."""

    def __init__(self, k0: int, value: float) -> None:
        self.k0, self.value = k0, value
        self.steps: list[int] = []

    def start(self, execution) -> None:
        self.component = execution.system.component("i")

    def next_step(self, k: int) -> int | None:
        return max(k, self.k0)

    def before_step(self, k: int) -> None:
        self.steps.append(k)
        if k >= self.k0:           # before_step(0) comes always, before the start values are read
            self.component.set({"u": self.value * (1 + k % 2)})


def test_a_user_observer_and_manipulator_in_a_run():
    """y' = u with u = 0 before step 3, then 2 on odd and 1 on even steps: y is a sum known exactly."""
    system = System()
    system.add(Integrator("i"))
    h, n = 0.125, 8
    observer, push = Events(), Push(3, 1.0)
    df = Execution(system, Experiment(start=0.0, stop=n * h, step=h), observers=[observer],
                   manipulators=[push]).run()
    assert push.steps == [0, 3, 4, 5, 6, 7]       # step 0 always, then each step next_step names
    u = [0.0 if k < 3 else 1.0 * (1 + k % 2) for k in range(n)]
    expected = np.concatenate([[0.0], np.cumsum(np.array(u) * h)])
    np.testing.assert_array_equal(df["i.y"].to_numpy(), expected)
    assert observer.y == list(expected[1:])
    assert observer.calls == [("start",), *[c for k in range(n) for c in (("before", k), ("after", k))],
                              ("finish",)]


def test_finish_reaches_the_observer_after_a_failure():
    from pycomps import Faulty

    from cosim.core.errors import ComponentError

    system = System()
    system.add(Faulty("f"))
    system.add(Gain("g"))
    observer = Events(watch=None)
    with pytest.raises(ComponentError):
        Execution(system, Experiment(start=0.0, stop=1.0, step=0.1), observers=[observer]).run()
    assert observer.calls[0] == ("start",) and observer.calls[-1] == ("finish",)
