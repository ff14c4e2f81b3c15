"""Python components inside a native run: the kernel calls them back (cosim/master/native/callbacks.py) and the
CSV, the errors and the end of the run are those of the Python step."""
from __future__ import annotations

import csv
import io

import pytest
from native_ways import WAYS, all_ways, run_way
from pycomps import Faulty, Gain, StepLog

from cosim.core.errors import SimulationTerminated
from cosim.core.python_component import PythonComponent
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("approximation", ["zoh", "linear"])
def test_python_components_called_back_give_the_python_step_s_bytes(build_test_fmu, tmp_path, algorithm,
                                                                    approximation):
    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0, "T": 0.05}))
        system.add(Gain("g"), step_multiplier=2)
        system.add(FMUComponent("b", build_test_fmu("first_order_lag", "3.0"), parameters={"T": 0.02}))
        system.add(StepLog("log"), step_multiplier=3)
        system.connect("a.y", "g.u", gain=-2.0, offset=0.5)
        system.connect("g.y", "b.u")
        system.connect("b.y", "a.u")
        system.connect("b.y", "log.u")
        return system
    data, notes, error, _ = all_ways(make, tmp_path, algorithm=algorithm, input_approximation=approximation)
    assert error is None and data.count(b"\n") == 32
    assert notes == ["native stepping: a, b in C; g, log called back from C"]


@pytest.mark.parametrize("mode, message", [(0, "raised RuntimeError: the model diverged"),
                                           (1, "non-finite value: y = nan"), (2, "non-finite value: y = inf")])
def test_a_failing_python_component_fails_the_native_run_as_the_python_step(build_test_fmu, tmp_path, mode,
                                                                           message):
    def make() -> System:
        system = System()
        system.add(Faulty("f"))
        f = system.component("f")
        f.fail_time, f.mode = 0.2, mode
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0")))
        system.connect("f.y", "a.u")
        return system
    data, notes, error, _ = all_ways(make, tmp_path)
    assert message in error and "component 'f'" in error and "t = 0.2 s (step 20 of 30)" in error
    assert notes == ["native stepping: a in C; f called back from C"]


class Ender(PythonComponent):
    """Asks to end the run in the step that reaches `at`."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("y", "output", 0.0)
        self.declare("at", "parameter", 0.125)

    def do_step(self, t: float, h: float) -> None:
        self.y = t + h
        if t + h >= self.at:
            raise SimulationTerminated(f"{self.name} is done", time=self.at)


def test_a_python_component_ending_the_run_inside_the_kernel(build_test_fmu, tmp_path):
    def make() -> System:
        system = System()
        system.add(Ender("e"))
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0")))
        system.connect("e.y", "a.u")
        return system
    data, _, error, execution = all_ways(make, tmp_path)
    assert error is None and execution.result.terminated == ("e", pytest.approx(0.125))
    assert data.decode().splitlines()[-1].startswith("0.125,0.13,")


def test_the_paper_loop_runs_natively_with_its_python_components_called_back(tmp_path, capsys):
    from cosim.cli import main
    from paths import ROOT

    scenario = ROOT / "scenarios" / "paper_smc_2hz.toml"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    plain = ["--no-compiled-components"]      # the shipped scenario chooses the compiled variants
    assert main(["run", str(scenario), "-o", str(a), "--quiet", "--stop-time", "0.2", *plain]) == 0
    out = capsys.readouterr().out
    assert "note: native stepping: shank, plant in C; reference, sensor, observer, controller called back" in out
    assert main(["run", str(scenario), "-o", str(b), "--quiet", "--stop-time", "0.2", "--no-native", *plain]) == 0
    assert "native stepping" not in capsys.readouterr().out
    assert a.read_bytes() == b.read_bytes()


class Label(PythonComponent):
    """A String output that names the sign of its input; from `bad_at` on it holds a number instead."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("label", "output", "", type="String")
        self.declare("bad_at", "parameter", 1e9)

    def do_step(self, t: float, h: float) -> None:
        self.label = 42 if t + h >= self.bad_at else ("up, \"rising\"" if self.u > 0.5 else "down")


def _string_chain(build_test_fmu, fmu, bad_at=1e9):
    def make() -> System:
        system = System()
        system.add(FMUComponent("lag", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0, "T": 0.1}))
        system.add(FMUComponent("x", fmu))
        system.add(FMUComponent("y", fmu), step_multiplier=2)
        system.add(Label("l"))
        system.component("l").bad_at = bad_at
        system.connect("lag.y", "x.Real_input")
        system.connect("x.Real_output", "y.Real_input", gain=2.0)
        system.connect("x.String_output", "y.String_input")
        system.connect("y.Real_output", "l.u")
        return system
    return make


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("every", [1, 3])
def test_string_outputs_are_recorded_with_the_rest_of_the_system_in_c(build_test_fmu, tmp_path, algorithm, every):
    """Every output recorded (the FMUs' String outputs too): the numeric ops stay in the kernel, only the String
    reads and the Python component are called back, and the CSV is the Python step's, byte for byte."""
    from raw_fmus import build_all_types

    make = _string_chain(build_test_fmu, build_all_types("2.0", tmp_path))
    runs = {way: run_way(make, tmp_path, way, every=every, algorithm=algorithm) for way in WAYS}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    data, notes, error, _ = runs["native"]
    assert error is None and notes == ["native stepping: lag, x in C; y, l called back from C"]
    header, *rows = list(csv.reader(io.StringIO(data.decode())))
    assert len(rows) == 1 + 30 // every and {"x.String_output", "y.String_output", "l.label"} <= set(header)
    assert {r[header.index("y.String_output")] for r in rows} == {'a, "quoted" text'}   # x's start value, moved
    assert {r[header.index("l.label")] for r in rows[1:]} == {"down", 'up, "rising"'}


def test_a_string_output_of_the_wrong_type_fails_the_native_run_as_the_python_step(build_test_fmu, tmp_path):
    from raw_fmus import build_all_types

    data, _, error, _ = all_ways(_string_chain(build_test_fmu, build_all_types("2.0", tmp_path), bad_at=0.15),
                                  tmp_path)
    assert "cannot record l.label (String): the value 42 is not of that type" in error
    assert data.count(b"\n") == 16      # the header, the start and the 14 steps before the failing one


def test_binary_outputs_of_an_fmi3_fmu_are_recorded_from_the_kernel(build_test_fmu, tmp_path):
    from raw_fmus import build_all_types

    at3 = build_all_types("3.0", tmp_path)

    def make() -> System:
        system = System()
        system.add(FMUComponent("lag", build_test_fmu("first_order_lag", "3.0"), parameters={"y0": 1.0, "T": 0.1}))
        system.add(FMUComponent("x", at3))
        system.add(FMUComponent("y", at3))
        system.connect("lag.y", "x.Float64_input")
        system.connect("x.Float64_output", "y.Float64_input", gain=-1.0)
        system.connect("x.Binary_output", "y.Binary_input")
        return system
    record = ["lag.y", "x.String_output", "x.Binary_output", "y.Float64_output", "y.Binary_output", "y.Int32_output"]
    runs = {way: run_way(make, tmp_path, way, record=record) for way in WAYS}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    assert runs["native"][1] == ["native stepping: lag, x in C; y called back from C"]
    header, *rows = list(csv.reader(io.StringIO(runs["native"][0].decode())))
    assert len(rows) == 31 and float(rows[-1][header.index("y.Float64_output")]) == -float(rows[-1][1])
    assert rows[-1][header.index("y.Binary_output")] == rows[-1][header.index("x.Binary_output")] == "0001ff"
