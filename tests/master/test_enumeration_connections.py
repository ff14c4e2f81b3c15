"""Integer <-> Enumeration connections (FMI 2.0 passes an Enumeration as an Integer, FMI 3.0 as an Int64; other
masters connect them), with every value carried into an Enumeration checked against its items, on the
interpreted, compiled and native steps."""
from __future__ import annotations

import pytest
from raw_fmus import build_all_types

from cosim.core.errors import ComponentError, ConfigError
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.core.variables import Variable
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from pycomps import Constant

WAYS = {"native": dict(native=True), "compiled": dict(native=False), "interpreted": dict(native=True, debug=True)}
ITEMS = "one of Option1 (1), Option2 (2), Option3 (3)"
RECORD = ["n2.count", "x2.Enumeration_output", "x3.Enumeration_output", "y.Int32_output"]


def _run(make, tmp_path, way: str, stop: float):
    csv = tmp_path / f"{way}.csv"
    flags = WAYS[way]
    execution = Execution(make(), Experiment(start=0.0, stop=stop, step=0.01, native=flags["native"]), RECORD,
                          csv=csv, keep=False, debug=flags.get("debug", False))
    error = None
    try:
        execution.execute()
    except ComponentError as exc:
        error = str(exc)
    return csv.read_text(), error, [n for n in execution.result.notes if n.startswith("native")]


def _three(make, tmp_path, stop: float):
    runs = {way: _run(make, tmp_path, way, stop) for way in WAYS}
    for way in ("compiled", "interpreted"):
        assert runs[way][:2] == runs["native"][:2], way
    return runs["native"]


@pytest.fixture(scope="module")
def all_types(tmp_path_factory):
    out = tmp_path_factory.mktemp("all_types")
    return {v: build_all_types(v, out) for v in ("2.0", "3.0")}


def _counting(build_test_fmu, all_types, start: int = 1):
    """Counters (FMI 2.0 and 3.0 Integer outputs, start, start+1, ...) into the Enumeration inputs of the all-types
    feedthroughs (FMI 2.0: an Integer; FMI 3.0: an Int64); x2's Enumeration output into y's Int32 input."""
    def make() -> System:
        system = System()
        for v, tag in (("2.0", "2"), ("3.0", "3")):
            system.add(FMUComponent(f"n{tag}", build_test_fmu("counter", v), parameters={"start_count": start}))
            system.add(FMUComponent(f"x{tag}", all_types[v]))
            system.connect(f"n{tag}.count", f"x{tag}.Enumeration_input")
        system.add(FMUComponent("y", all_types["3.0"]))
        system.connect("x2.Enumeration_output", "y.Int32_input")
        return system
    return make


def _column(csv: str, name: str) -> list[str]:
    rows = [line.split(",") for line in csv.splitlines()]
    return [r[rows[0].index(name)] for r in rows[1:]]


def test_integer_to_enumeration_and_back(build_test_fmu, all_types, tmp_path):
    csv, error, notes = _three(_counting(build_test_fmu, all_types), tmp_path, stop=0.02)
    assert error is None
    assert _column(csv, "n2.count") == ["1", "2", "3"]
    assert _column(csv, "x2.Enumeration_output") == ["1", "2", "3"]     # the feedthrough, Gauss-Seidel
    assert _column(csv, "x3.Enumeration_output") == ["1", "2", "3"]
    assert _column(csv, "y.Int32_output") == ["1", "2", "3"]
    assert notes == ["native stepping: n2, n3, y in C; x2, x3 called back from C"]


def test_a_value_that_is_no_item_fails_naming_the_connection(build_test_fmu, all_types, tmp_path):
    """The counters reach 4 in the step from 0.02 s, and x2 (before x3 in the stepping order) takes it in that
    step (Gauss-Seidel)."""
    csv, error, _ = _three(_counting(build_test_fmu, all_types), tmp_path, stop=0.1)
    assert error == (f"connection n2.count -> x2.Enumeration_input: 4 is not a value of the Enumeration "
                     f"x2.Enumeration_input ({ITEMS}) at t = 0.02 s (step 2 of 10)")
    assert _column(csv, "n2.count") == ["1", "2", "3"]      # every row computed before the failing step


def test_a_start_value_that_is_no_item_fails_naming_the_connection(build_test_fmu, all_types):
    """count = 0 after initialisation: refused when the master hands the initial outputs on."""
    execution = Execution(_counting(build_test_fmu, all_types, start=0)(), Experiment(start=0.0, stop=0.02, step=0.01))
    with pytest.raises(ComponentError) as caught:
        execution.execute()
    assert str(caught.value).startswith(f"connection n2.count -> x2.Enumeration_input: 0 is not a value of the "
                                        f"Enumeration x2.Enumeration_input ({ITEMS})")


def test_connections_that_stay_refused(build_test_fmu, all_types):
    system = System()
    system.add(FMUComponent("x", all_types["3.0"]))
    system.add(FMUComponent("g", build_test_fmu("gain", "2.0")))
    system.add(Constant("c"))
    with pytest.raises(ConfigError, match="type mismatch: g.y is Float64, x.Enumeration_input is Enumeration"):
        system.connect("g.y", "x.Enumeration_input")
    with pytest.raises(ConfigError, match="type mismatch: x.Enumeration_output is Enumeration, x.Boolean_input"):
        system.connect("x.Enumeration_output", "x.Boolean_input")
    wide = Constant("w")
    wide.variables["y"] = Variable("y", 9, type="Enumeration", causality="output", variability="discrete",
                                   items=(("small", 1), ("large", 300)))
    system.add(wide)
    with pytest.raises(ConfigError, match=r"w.y has items large \(300\) outside x.Int8_input's Int8 range "
                                          r"\[-128, 127\]"):
        system.connect("w.y", "x.Int8_input")
