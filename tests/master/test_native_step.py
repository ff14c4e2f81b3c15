"""The native kernel (cosim/master/native) against the Python step on FMU-only systems: the same CSV byte for byte,
and the same error, note and last row when something fails inside the kernel.

Each case runs three ways: the kernel (the default), the compiled Python step (native = false) and the
interpreted step (debug). The reference is the Python step, which tests/master/test_step_equivalence.py and the
engine tests check against analytic solutions.
"""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pytest

from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from cosim.master.manipulators import Event
from cosim.master.observers import Observer

WAYS = {"native": dict(native=True), "compiled": dict(native=False), "interpreted": dict(native=True, debug=True)}


def _run(make, tmp_path: Path, way: str, exp: dict, **options):
    """(CSV bytes, notes, the error raised or None, the execution) of one run of make() the given way."""
    csv = tmp_path / f"{way}.csv"
    flags = WAYS[way]
    execution = Execution(make(), Experiment(**exp, native=flags["native"]), csv=csv, keep=False,
                          debug=flags.get("debug", False), **options)
    error = None
    try:
        execution.execute()
    except ComponentError as exc:
        error = exc
    return csv.read_bytes(), execution.result.notes, error, execution


def _native_note(notes: list[str]) -> str:
    return next((n for n in notes if n.startswith("native stepping")), "")


def _same(make, tmp_path, exp, **options):
    """Run the three ways; assert the kernel ran and everything matches; the native run's results."""
    runs = {way: _run(make, tmp_path, way, exp, **options) for way in WAYS}
    native = runs["native"]
    assert _native_note(native[1]).endswith(" in C"), native[1]
    for way in ("compiled", "interpreted"):
        other = runs[way]
        assert other[0] == native[0], way
        note = _native_note(native[1])
        assert [n for n in other[1] if not n.startswith("native")] == [n for n in native[1] if n != note]
        assert str(other[2]) == str(native[2]), way
        assert other[3].result.terminated == native[3].result.terminated
    return native


# every algorithm, multi-rate, linear inputs, gain and offset, FMI 2.0 and 3.0, events --------------------------
CASES = list(itertools.product(("gauss-seidel", "jacobi"), ("zoh", "linear"), (1, 3), (False, True)))


def _loop(build_test_fmu, multiplier: int):
    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"),
                                parameters={"T": 0.05, "K": 1.0, "y0": 1.0, "n_substeps": 4}))
        system.add(FMUComponent("b", build_test_fmu("first_order_lag", "3.0"),
                                parameters={"T": 0.02, "K": -0.8, "n_substeps": 4}), step_multiplier=multiplier)
        system.add(FMUComponent("g", build_test_fmu("gain", "2.0")))
        system.add(FMUComponent("i", build_test_fmu("integrator", "2.0")), step_multiplier=2)
        system.connect("b.y", "a.u")
        system.connect("a.y", "g.u", gain=2.5, offset=-0.25)
        system.connect("g.y", "b.u")
        system.connect("g.y", "i.u", gain=-1.0 / 3.0)
        return system
    return make


@pytest.mark.parametrize("algorithm, approximation, multiplier, events", CASES,
                         ids=[f"{a}-{x}-x{m}{'-events' if e else ''}" for a, x, m, e in CASES])
def test_the_kernel_writes_the_bytes_of_the_python_step(build_test_fmu, tmp_path, algorithm, approximation,
                                                        multiplier, events):
    schedule = [Event(0.05, {"g.k": 1.5}), Event(0.1, {"g.k": 0.5}, duration=0.04)] if events else []
    exp = dict(start=0.0, stop=0.3, step=0.01, algorithm=algorithm, input_approximation=approximation)
    data, _, error, _ = _same(_loop(build_test_fmu, multiplier), tmp_path, exp, events=schedule, chunk_rows=7)
    assert error is None and data.count(b"\n") == 32


@pytest.mark.parametrize("every", [1, 4])
def test_recording_every_k_th_step_and_observers_of_every_step(build_test_fmu, tmp_path, every):
    class Count(Observer):
        def __init__(self) -> None:
            self.steps = 0

        def after_step(self, k: int) -> None:
            self.steps += 1

    counts = []

    def options():
        counts.append(Count())
        return counts[-1]
    exp = dict(start=0.0, stop=0.4, step=0.01)
    runs = {way: _run(_loop(build_test_fmu, 1), tmp_path, way, exp, every=every, chunk_rows=3,
                      observers=[options()]) for way in WAYS}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    assert [c.steps for c in counts] == [40, 40, 40]


# integer and Boolean connections between FMI 2.0 and 3.0, Float32 with a gain ---------------------------------
def _typed(build_test_fmu, tmp_path):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from raw_fmus import build_all_types

    at2, at3 = build_all_types("2.0", tmp_path), build_all_types("3.0", tmp_path)

    def make() -> System:
        system = System()
        system.add(FMUComponent("n", build_test_fmu("counter", "2.0"), parameters={"increment": 3}))
        system.add(FMUComponent("m", build_test_fmu("counter", "3.0"), parameters={"increment": -7}))
        system.add(FMUComponent("x", at2))
        system.add(FMUComponent("y", at3))
        system.add(FMUComponent("z", at3))
        system.connect("n.count", "x.Integer_input")
        system.connect("n.even", "x.Boolean_input")
        system.connect("x.Integer_output", "y.Int32_input")
        system.connect("x.Boolean_output", "y.Boolean_input")
        system.connect("m.count", "z.Int32_input")
        system.connect("m.even", "z.Boolean_input")
        system.connect("x.Real_output", "y.Float64_input")
        system.connect("y.Float32_output", "z.Float32_input", gain=1.0 / 3.0, offset=0.1)
        for t in ("Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "Enumeration"):
            system.connect(f"y.{t}_output", f"z.{t}_input")
        return system
    record = [f"{c}.{t}_output" for c in ("y", "z") for t in ("Float32", "Float64", "Int8", "UInt8", "Int16",
                                                              "UInt16", "Int32", "UInt32", "Int64", "Boolean",
                                                              "Enumeration")] + ["x.Integer_output", "x.Boolean_output"]
    return make, record


def test_integer_boolean_and_float32_connections(build_test_fmu, tmp_path):
    make, record = _typed(build_test_fmu, tmp_path)
    data, _, error, _ = _same(make, tmp_path, dict(start=0.0, stop=0.2, step=0.01), record=record, chunk_rows=6)
    assert error is None
    rows = [line.split(",") for line in data.decode().splitlines()]
    header, last = rows[0], rows[-1]
    assert last[header.index("y.Int32_output")] == str(3 * 20)        # the counter, through two FMUs
    assert last[header.index("z.Boolean_output")] == "1"             # -140 is even
    assert {r[header.index("y.Boolean_output")] for r in rows[1:]} == {"0", "1"}


# failures inside the kernel --------------------------------------------------------------------------------
@pytest.mark.parametrize("mode, message", [(5, "fmi2DoStep returned Error"), (6, "without asking to terminate"),
                                           (8, "non-finite value: y = nan"), (9, "fmi2DoStep returned Fatal"),
                                           (10, "non-finite value: y = inf")])
def test_a_failure_in_the_kernel_is_the_python_step_s_failure(build_test_fmu, tmp_path, mode, message):
    def make() -> System:
        system = System()
        system.add(FMUComponent("lag", build_test_fmu("first_order_lag", "3.0")))
        system.add(FMUComponent("c", build_test_fmu("crasher", "2.0"), parameters={"mode": mode, "fail_time": 0.25}))
        system.connect("lag.y", "c.u")
        return system
    data, _, error, _ = _same(make, tmp_path, dict(start=0.0, stop=0.5, step=0.01), chunk_rows=4)
    assert error is not None and message in str(error) and error.component == "c"
    assert "at t = 0.25 s (step 25 of 50)" in str(error) or "at t = 0.24 s (step 24 of 50)" in str(error)
    assert data.count(b"\n") in (25, 26)     # header and every row before the failing step


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_request_to_end_the_run_inside_the_kernel(build_test_fmu, tmp_path, version):
    """The stopper ends the run at 0.3 s; the lag stepped after it completes that step (Gauss-Seidel)."""
    def make() -> System:
        system = System()
        system.add(FMUComponent("m", build_test_fmu("stopper", version), parameters={"t_stop": 0.3}))
        system.add(FMUComponent("lag", build_test_fmu("first_order_lag", "2.0")))
        system.connect("m.y", "lag.u", gain=2.0)
        return system
    data, notes, error, execution = _same(make, tmp_path, dict(start=0.0, stop=1.0, step=0.01), every=7)
    assert error is None and execution.result.terminated == ("m", pytest.approx(0.3))
    assert any("asked to end the simulation" in n for n in notes)
    assert data.decode().splitlines()[-1].startswith("0.3,")


# no compiler, a system it cannot run, the scenario key and the command line -----------------------------------
def test_without_a_compiler_the_python_step_runs_with_a_note(build_test_fmu, tmp_path, monkeypatch):
    make = _loop(build_test_fmu, 1)
    make()                                          # the FMUs built before the compiler goes
    reference = _run(make, tmp_path, "compiled", dict(start=0.0, stop=0.1, step=0.01))
    monkeypatch.setenv("COSIM_BUILD_DIR", str(tmp_path / "empty-cache"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    data, notes, error, _ = _run(make, tmp_path, "native", dict(start=0.0, stop=0.1, step=0.01))
    assert data == reference[0] and error is None
    assert "native stepping unavailable (the C compiler in $CC" in _native_note(notes)
    assert _native_note(notes).endswith("the compiled Python step runs")


def test_a_string_output_of_a_python_component_keeps_the_rest_of_the_system_in_c(build_test_fmu, tmp_path):
    from cosim.core.python_component import PythonComponent

    class Label(PythonComponent):
        def __init__(self, name: str) -> None:
            super().__init__(name)
            self.declare("u", "input", 0.0)
            self.declare("text", "output", "low")

        def do_step(self, t: float, h: float) -> None:
            self.text = "high" if self.u > 0.5 else "low"

    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0}))
        system.add(Label("g"))
        system.connect("a.y", "g.u")
        return system
    data, notes, _, _ = _run(make, tmp_path, "native", dict(start=0.0, stop=1.0, step=0.01))
    assert data == _run(make, tmp_path, "compiled", dict(start=0.0, stop=1.0, step=0.01))[0]
    assert b"high" in data and b"low" in data
    assert _native_note(notes) == "native stepping: a in C; g called back from C"


def test_the_scenario_key_and_the_command_line(build_test_fmu, tmp_path, capsys):
    from cosim.cli import main

    lag = build_test_fmu("first_order_lag", "2.0")
    gain = build_test_fmu("gain", "3.0")
    text = ('connections = [{ from = "a.y", to = "g.u", gain = 2.0 }]\n[experiment]\nstop = 0.5\nstep = 0.01\n'
            f'NATIVE[components.a]\nfmu = "{lag}"\n[components.g]\nfmu = "{gain}"\n')
    outputs = {}
    for label, native, args in (("default", "", []), ("flag", "", ["--no-native"]),
                                ("off", "native = false\n", []), ("on", "native = true\n", [])):
        path = tmp_path / f"{label}.toml"
        path.write_text(text.replace("NATIVE", native))
        outputs[label] = tmp_path / f"{label}.csv"
        assert main(["run", str(path), "-o", str(outputs[label]), "--quiet", *args]) == 0
        out = capsys.readouterr().out
        assert ("note: native stepping: a, g in C" in out) == (label in ("default", "on")), (label, out)
    assert len({p.read_bytes() for p in outputs.values()}) == 1
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("NATIVE", 'native = "yes"\n'))
    assert main(["run", str(path), "-o", str(tmp_path / "bad.csv")]) == 2
    assert "[experiment] native must be true or false, not 'yes'" in capsys.readouterr().err


@pytest.mark.parametrize("precision", [1, 3, 6, 12, 17, 25])
def test_the_kernel_formats_float_rows_as_numpy_savetxt(precision):
    """The recorder's float-only chunks are formatted in C in a native run: the text of np.savetxt, value for value."""
    import io

    import numpy as np

    from cosim.master.native.runner import csv_text

    rng = np.random.default_rng(14)
    special = [0.0, -0.0, 1.0, -1.0, 0.1, 1e-5, 1e-4, 123456789012.0, 1e16, 1e-300, 5e-324, 2.5, 0.5e-4,
               1.7976931348623157e308, float("nan"), -float("nan"), float("inf"), -float("inf"), 9.9999999999995, 0.15,
               1 / 3]
    values = np.concatenate([special, rng.normal(size=200) * 10.0 ** rng.integers(-20, 20, size=200)])
    block = values[: len(values) // 7 * 7].reshape(-1, 7)
    expected = io.StringIO()
    np.savetxt(expected, block, fmt=f"%.{precision}g", delimiter=",")

    assert csv_text(block, precision) == expected.getvalue()
