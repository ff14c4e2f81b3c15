"""The narrow interfaces between master objects: the row sink the recorder and the native kernel write, the CSV
formatter, the view an observer gets instead of the Execution, and the execution's immutable options.

References: exact sums (an integrator of a constant input on a step of 1/8 s), np.savetxt's text, Python's own
formatting of each type."""
from __future__ import annotations

import dataclasses
import io
from array import array
from pathlib import Path

import numpy as np
import pytest
from pycomps import Integrator

from cosim import Simulation
from cosim.core.errors import ComponentError, ConfigError
from cosim.core.experiment import Experiment
from cosim.core.step_control_settings import StepControl
from cosim.core.system import System
from cosim.master.csv_format import csv_field, float_rows, typed_rows
from cosim.master.algorithm import FixedStepAlgorithm
from cosim.master.execution import Execution, ExecutionOptions, algorithm_for
from cosim.master.observers import Observer, RunView
from cosim.master.row_sink import RowSink
from cosim.master.step_control import VariableStepAlgorithm

H, N = 0.125, 8


def _system(u: float = 2.0) -> System:
    system = System()
    system.add(Integrator("i"))
    system.component("i").set({"u": u})
    return system


# the CSV formatter and the row sink ------------------------------------------------------------------------
def test_float_rows_write_what_np_savetxt_writes():
    block = np.array([[0.0, 1 / 3, -2.5e-300], [1e17, np.nan, -np.inf], [123456789.123, 1e-5, 5e-324]])
    for precision in (1, 6, 12, 17):
        expected = io.StringIO()
        np.savetxt(expected, block, fmt=f"%.{precision}g", delimiter=",")
        assert float_rows(block, precision) == expected.getvalue()


def test_typed_rows_write_each_type_as_what_it_is():
    block = np.array([[0.5, 0.1], [1.0, 0.2]])
    objects = [3, True, 'a "b", c', b"\x01\xff", -7, 0, "plain", None]
    types = ["Float64", "Float32", "Int32", "Boolean", "String", "Binary"]
    text = typed_rows(block, objects, types, [0, 1], [2, 3, 4, 5], 12)
    assert text == ('0.5,0.1,3,1,"a ""b"", c",01ff\n'
                    "1,0.2,-7,0,plain,\n")
    assert csv_field(" x") == '" x"' and csv_field("x") == "x"


def test_a_row_sink_filled_by_hand_streams_its_chunks_and_keeps_them(tmp_path):
    """A writer other than the recorder (as the kernel is) fills rows through the public members only."""
    csv = tmp_path / "rows.csv"
    sink = RowSink(["time", "a.x", "a.n"], ["Float64", "Float64", "Int64"], rows=2, csv=csv, keep=True, precision=6)
    sink.open()
    for i in range(5):
        p = sink.position[0]
        sink.floats[p * sink.nf:(p + 1) * sink.nf] = array("d", [i * 0.5, i / 3])
        sink.objects[p * sink.no] = i * 10
        sink.position[0] = p + 1
        if sink.position[0] == sink.rows:
            sink.flush()
    sink.close()
    lines = csv.read_text().splitlines()
    assert lines[0] == "time,a.x,a.n"
    assert lines[1:] == [f"{i * 0.5:.6g},{i / 3:.6g},{i * 10}" for i in range(5)]
    assert sink.rows_written == 5
    df = sink.dataframe()
    assert df["a.n"].dtype == np.int64 and df["a.n"].tolist() == [0, 10, 20, 30, 40]


def test_a_float_formatter_replaces_the_text_of_float_only_chunks_only(tmp_path):
    floats = RowSink(["time"], ["Float64"], 4, tmp_path / "f.csv", keep=False, precision=12)
    mixed = RowSink(["time", "n"], ["Float64", "Int32"], 4, tmp_path / "m.csv", keep=False, precision=12)
    for sink in (floats, mixed):
        sink.use_float_formatter(lambda block: "from the formatter\n" * len(block))
        sink.open()
        sink.position[0] = 1
        sink.objects[:1] = [1] * sink.no
        sink.close()
    assert (tmp_path / "f.csv").read_text() == "time\nfrom the formatter\n"
    assert (tmp_path / "m.csv").read_text() == "time,n\n0,1\n"


# the observer's view ---------------------------------------------------------------------------------------
class Watch(Observer):
    """Reads i.y after every step through its view, and leaves a note."""

    def start(self, view) -> None:
        self.view = view
        self.y = [view.get("i.y")]
        self.times = [float(view.experiment.start)]
        self.slot = view.slot(("i", "y"))
        self.unit_type = view.variable("i.y").type

    def after_step(self, k: int) -> None:
        self.y.append(self.view.get("i.y"))
        self.times.append(self.view.time_after(k))

    def finish(self) -> None:
        self.view.note(f"watched {len(self.y)} values")


def test_an_observer_sees_values_by_signal_not_the_execution():
    watch = Watch()
    ex = Execution(_system(), Experiment(start=0.0, stop=N * H, step=H, native=False), observers=[watch])
    df = ex.run()
    assert isinstance(watch.view, RunView) and not isinstance(watch.view, Execution)
    assert not hasattr(watch.view, "algorithm") and not hasattr(watch.view, "observers")
    assert watch.y == [2.0 * H * k for k in range(N + 1)]          # y = u t, exact on this grid
    assert watch.times == df["time"].tolist() == [H * k for k in range(N + 1)]
    assert watch.slot is not None and watch.unit_type == "Float64"
    assert f"watched {N + 1} values" in ex.result.notes


def test_the_view_s_time_is_the_variable_step_loop_s_time():
    watch = Watch()
    control = StepControl(tolerance=1e-3, min_step=1e-3, max_step=0.25)
    ex = Execution(_system(), Experiment(start=0.0, stop=1.0, step=0.01, step_control=control), observers=[watch])
    df = ex.run()
    assert watch.times == df["time"].tolist()        # every accepted step's end, as the recorder wrote it
    assert watch.y == df["i.y"].tolist()


def test_reading_an_unknown_signal_through_the_view_names_it():
    class Bad(Observer):
        def start(self, view) -> None:
            view.get("i.nope")

    with pytest.raises(ConfigError, match="nope"):
        Execution(_system(), Experiment(stop=H, step=H), observers=[Bad()]).run()


# the options -------------------------------------------------------------------------------------------------
def test_options_are_one_immutable_object_and_the_old_keywords_make_it():
    ex = Execution(_system(), Experiment(stop=H, step=H), every=2, precision=6, debug=True)
    assert ex.options == ExecutionOptions(every=2, precision=6, debug=True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ex.options.debug = False
    with pytest.raises(AttributeError, match="ExecutionOptions"):
        ex.debug = False                       # an attribute written after construction would be silently ignored
    with pytest.raises(AttributeError, match="ExecutionOptions"):
        ex.native = False
    with pytest.raises(TypeError, match="debug"):
        Execution(_system(), Experiment(stop=H, step=H), debug=True, options=ExecutionOptions())


def test_options_change_before_the_run_and_not_after_it(tmp_path):
    ex = Execution(_system(), Experiment(stop=N * H, step=H, native=True),
                   options=ExecutionOptions(csv=tmp_path / "out.csv", every=4))
    ex.configure(native=False)
    assert not ex.native
    with pytest.raises(ConfigError, match="every"):
        ex.configure(every=2)                # the recorder is made: a change would be lost
    with Simulation(ex) as sim:
        with pytest.raises(ConfigError, match="started"):
            ex.configure(debug=True)
        sim.run()
    assert Path(tmp_path / "out.csv").read_text().splitlines()[1:] == ["0,0", "0.5,1", "1,2"]
    assert "native stepping" not in " ".join(ex.result.notes)


def test_a_failure_in_a_step_is_located_at_that_step():
    class Fails(Integrator):
        def do_step(self, t: float, h: float) -> None:
            if t >= 3 * H:
                raise RuntimeError("broken")
            super().do_step(t, h)

    system = System()
    system.add(Fails("i"))
    with pytest.raises(ComponentError) as info:
        Execution(system, Experiment(stop=N * H, step=H, native=False)).run()
    assert info.value.time == 3 * H and "step 3 of 8" in str(info.value)


# the algorithm handed to the execution -------------------------------------------------------------------------
class Logged(FixedStepAlgorithm):
    """The fixed-step algorithm, with the calls the Execution makes logged."""

    def __init__(self, system, experiment, log) -> None:
        super().__init__(system, experiment)
        self.log = log

    def initialize(self, observed=(), debug=False) -> None:
        self.log.append(("initialize", list(observed)))
        super().initialize(observed, debug)

    def start(self) -> None:
        self.log.append(("start",))
        super().start()

    def finish(self) -> None:
        self.log.append(("finish",))


class Calls(Observer):
    def __init__(self, log) -> None:
        self.log = log

    def start(self, view) -> None:
        self.log.append(("observer start",))

    def after_step(self, k: int) -> None:
        self.log.append(("after", k))


def test_the_execution_runs_the_algorithm_it_is_handed_in_the_interface_s_order():
    log: list = []
    system = _system()
    exp = Experiment(stop=2 * H, step=H, native=False)
    ex = Execution(system, exp, record=["i.y"], observers=[Calls(log)], algorithm=Logged(system, exp, log))
    df = ex.run()
    assert log == [("initialize", [("i", "y")]), ("start",), ("observer start",), ("after", 0), ("after", 1),
                   ("finish",)]
    assert df["i.y"].tolist() == [0.0, 2 * H, 4 * H]
    assert isinstance(algorithm_for(system, exp), FixedStepAlgorithm)
    control = StepControl(tolerance=1e-3, min_step=1e-3, max_step=0.25)
    assert isinstance(algorithm_for(system, dataclasses.replace(exp, step_control=control)), VariableStepAlgorithm)


@pytest.mark.parametrize("control", [None, StepControl(tolerance=1e-3, min_step=1e-3, max_step=0.25)],
                         ids=["fixed", "variable"])
def test_an_observer_ahead_of_the_recorder_is_told_and_the_recorder_still_records(control):
    """The loops find the recorder by itself, not as the first observer."""
    log: list = []
    ex = Execution(_system(), Experiment(stop=N * H, step=H, step_control=control, native=False))
    ex.observers.insert(0, Calls(log))
    df = ex.run()
    steps = [e[1] for e in log if e[0] == "after"]
    assert steps == list(range(len(df) - 1)) and len(df) > 1
    assert df["i.y"].tolist() == [2.0 * t for t in df["time"]]      # y = u t: every row of the recorder's
