"""FMI 3.0 arrays of Float64: elements as `name[i]` scalars, on the slow and the fast path.

The test model (tests/fmus_raw/array_gain) is hand-written C with its own modelDescription.xml:
u[3] input (start 0.5 -1 4), k[3] tunable parameter (start 1 2 3), y = k .* u output whose length is
the structural parameter n = 3, and sum = y[0] + y[1] + y[2].
"""
from __future__ import annotations

from pathlib import Path

import pytest

from cosim.master.algorithm import Experiment
from cosim.core.component import FastFunction
from cosim.core.python_component import PythonComponent
from cosim.master.execution import Execution
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.manipulators import Event
from cosim.core.system import System
from cosim.master.simulation import simulate
from raw_fmus import build_raw_fmu
from paths import TESTS

RAW = TESTS / "fmus_raw" / "array_gain"


@pytest.fixture(scope="module")
def array_gain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_raw_fmu(RAW, tmp_path_factory.mktemp("array_gain"))


class Ramp(PythonComponent):
    """y = 2 (t + h) at the end of each step, 0 at the start."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("y", "output", 0.0)

    def do_step(self, t: float, h: float) -> None:
        self.y = 2.0 * (t + h)


class Scale(PythonComponent):
    """y = 10 u."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)

    def exit_initialization(self) -> None:
        self.y = 10.0 * self.u

    def do_step(self, t: float, h: float) -> None:
        self.y = 10.0 * self.u


def test_validates_and_exposes_elements(array_gain):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(array_gain)) == []
    comp = FMUComponent("ag", array_gain)
    assert list(comp.variables) == ["time", "n", "u[0]", "u[1]", "u[2]", "k[0]", "k[1]", "k[2]",
                                    "y[0]", "y[1]", "y[2]", "sum"]
    assert comp.inputs() == ["u[0]", "u[1]", "u[2]"]
    assert comp.outputs() == ["y[0]", "y[1]", "y[2]", "sum"]
    assert [comp.variable(f"u[{i}]").start for i in range(3)] == [0.5, -1.0, 4.0]
    assert [comp.variable(f"k[{i}]").start for i in range(3)] == [1.0, 2.0, 3.0]
    assert {(v.vr, v.extra["element"], v.extra["size"]) for n, v in comp.variables.items() if n.startswith("y")} \
        == {(3, 0, 3), (3, 1, 3), (3, 2, 3)}
    assert comp.variable("n").start == 3 and "size" not in comp.variable("sum").extra


def test_slow_get_set_round_trip_of_one_element(array_gain):
    comp = FMUComponent("ag", array_gain, parameters={"k[1]": 5.0})
    comp.instantiate()
    try:
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        assert comp.get(["k[0]", "k[1]", "k[2]"]) == [1.0, 5.0, 3.0]
        comp.set({"u[2]": -2.0})
        assert comp.get(["u[0]", "u[1]", "u[2]", "y[2]", "sum", "time"]) == [0.5, -1.0, -2.0, -6.0, -10.5, 0.0]
        comp.set({"k[0]": 4.0, "u[1]": 0.25})
        comp.do_step(0.0, 0.1)
        assert comp.get(["y[0]", "y[1]", "y[2]", "k[2]"]) == [2.0, 1.25, -6.0, 3.0]
        comp.reset()
        comp.set({"k[2]": 7.0})
        comp.enter_initialization()
        comp.exit_initialization()
        assert comp.get(["k[0]", "k[1]", "k[2]", "u[1]"]) == [1.0, 2.0, 7.0, -1.0]
    finally:
        comp.free()


def test_connections_parameters_events_and_recording(array_gain):
    """A Python ramp drives u[1], a parameter sets k[2], an event changes k[0] at t = 0.5; y[0] and y[1] drive
    Python components. Undriven elements keep their start values through every fast-path write."""
    system = System()
    system.add(Ramp("ramp"))
    system.add(FMUComponent("ag", array_gain, parameters={"k[2]": 0.5}))
    system.add(Scale("s0"))
    system.add(Scale("s1"))
    system.connect("ramp.y", "ag.u[1]")
    system.connect("ag.y[0]", "s0.u")
    system.connect("ag.y[1]", "s1.u")
    assert system.expand(["ag.y*"]) == [("ag", "y[0]"), ("ag", "y[1]"), ("ag", "y[2]")]
    assert system.expand(["ag.y[1]", "ag.k[2]"]) == [("ag", "y[1]"), ("ag", "k[2]")]
    ex = Execution(system, Experiment(stop=1.0, step=0.25), events=[Event(time=0.5, values={"ag.k[0]": 3.0})])
    df = ex.run()
    assert list(df.columns) == ["time", "ramp.y", "ag.y[0]", "ag.y[1]", "ag.y[2]", "ag.sum", "s0.y", "s1.y"]
    u = [[0.5, 2.0 * t, 4.0] for t in (0.0, 0.25, 0.5, 0.75, 1.0)]
    k = [[1.0, 2.0, 0.5]] * 3 + [[3.0, 2.0, 0.5]] * 2   # the event acts from the step starting at 0.5
    y = [[ki * ui for ki, ui in zip(kr, ur)] for kr, ur in zip(k, u)]
    assert df[["ag.y[0]", "ag.y[1]", "ag.y[2]"]].values.tolist() == y
    assert df["ag.sum"].tolist() == [sum(row) for row in y]
    assert df["s0.y"].tolist() == [5.0, 5.0, 5.0, 15.0, 15.0]
    assert df["s1.y"].tolist() == [0.0, 10.0, 20.0, 30.0, 40.0]


def test_fast_path_reader_and_writer_with_elements(array_gain):
    """Readers and writers mixing scalars and elements keep the requested order; a writer leaves the
    elements it does not write as last set, slow-path sets included. Pure-scalar ones stay inlinable."""
    comp = FMUComponent("ag", array_gain)
    comp.instantiate()
    try:
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.exit_initialization()
        buf, fetch = comp.reader(["sum", "y[2]", "u[0]", "y[0]", "y[2]"])
        wbuf, flush = comp.writer(["u[2]", "k[1]"])
        assert not isinstance(fetch, FastFunction) and not isinstance(flush, FastFunction)
        assert isinstance(comp.reader(["sum", "time"])[1], FastFunction)
        fetch()
        assert list(buf) == [10.5, 12.0, 0.5, 0.5, 12.0]
        comp.set({"u[0]": 8.0})
        wbuf[:] = [-1.0, 0.5]
        flush()
        fetch()
        assert list(buf) == [4.5, -3.0, 8.0, 8.0, -3.0]
        assert comp.get(["u[0]", "u[1]", "u[2]", "k[0]", "k[1]", "k[2]"]) == [8.0, -1.0, -1.0, 1.0, 0.5, 3.0]
        comp.set({"k[0]": 0.25})
        flush()
        assert comp.get(["k[0]", "k[1]", "y[0]"]) == [0.25, 0.5, 2.0]
    finally:
        comp.free()


def test_isolated_run_matches_in_process(array_gain):
    """Elements through an isolated component's shared buffers: the same run, bit for bit."""
    from cosim.fmi.isolation.proxy import IsolatedFMUComponent

    def run(cls):
        system = System()
        system.add(Ramp("ramp"))
        system.add(cls("ag", array_gain, parameters={"k[2]": 0.5}))
        system.connect("ramp.y", "ag.u[1]")
        return simulate(system, 0.0, 1.0, 0.25)
    df = run(FMUComponent)
    assert df["ag.y[1]"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert df.equals(run(IsolatedFMUComponent))


def test_two_dimensional_names_are_row_major(tmp_path):
    import fmpy

    from cosim.fmi.model_description import read_variables

    xml = (RAW / "modelDescription.xml").read_text()
    xml = xml.replace('start="1 2 3">\n      <Dimension start="3"/>',
                      'start="1 2 3 4 5 6">\n      <Dimension start="2"/>\n      <Dimension start="3"/>')
    (tmp_path / "modelDescription.xml").write_text(xml)
    variables = read_variables(fmpy.read_model_description(str(tmp_path / "modelDescription.xml")), True)
    k = {n: (v.start, v.extra["element"], v.extra["size"]) for n, v in variables.items() if n.startswith("k")}
    assert k == {"k[0,0]": (1.0, 0, 6), "k[0,1]": (2.0, 1, 6), "k[0,2]": (3.0, 2, 6),
                 "k[1,0]": (4.0, 3, 6), "k[1,1]": (5.0, 4, 6), "k[1,2]": (6.0, 5, 6)}
