"""Every FMI 2.0 and 3.0 variable type, end to end, on the hand-written all-types Feedthrough FMUs.

tests/fmus_raw/all_types2 (FMI 2.0: Real, Integer, Boolean, String, Enumeration) and all_types3 (FMI 3.0:
Float32, Float64, Int8 ... UInt64, Boolean, String, Binary, Enumeration) have, per type T, T_parameter,
T_input and T_output = T_input. The expected values below are the C start values and the values set,
written out by hand: the CSV must hold exactly them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.core.python_component import PythonComponent
from raw_fmus import build_all_types

TYPES3 = ["Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
          "Boolean", "String", "Binary", "Enumeration"]
TYPES2 = ["Real", "Integer", "Boolean", "String", "Enumeration"]
# CSV text of each output at the start values of the inputs (the C code's start values)
START3 = ["0.1", "0.1", "-128", "255", "-32768", "65535", "-2147483648", "4294967295", "-9223372036854775808",
          "18446744073709551615", "0", '"a, ""quoted"" text"', "0001ff", "1"]
START2 = ["0.1", "-2147483648", "0", '"a, ""quoted"" text"', "1"]
# values given with --set (command-line text) and their CSV text
SET3 = {"Float32": ("0.3", "0.3"), "Float64": ("-2.5e-7", "-2.5e-07"), "Int8": ("127", "127"),
        "UInt8": ("0", "0"), "Int16": ("32767", "32767"), "UInt16": ("1", "1"),
        "Int32": ("2147483647", "2147483647"), "UInt32": ("7", "7"),
        "Int64": ("9223372036854775807", "9223372036854775807"), "UInt64": ("12345678901234567890",
                                                                            "12345678901234567890"),
        "Boolean": ("true", "1"), "String": ("x,y", '"x,y"'), "Binary": ("cafe", "cafe"),
        "Enumeration": ("Option3", "3")}
SET2 = {"Real": ("-2.5e-7", "-2.5e-07"), "Integer": ("2147483647", "2147483647"), "Boolean": ("1", "1"),
        "String": ("x,y", '"x,y"'), "Enumeration": ("2", "2")}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("all_types")
    return {v: build_all_types(v, out) for v in ("2.0", "3.0")}


def cases(version: str) -> tuple[list[str], list[str], dict]:
    return (TYPES2, START2, SET2) if version == "2.0" else (TYPES3, START3, SET3)


def scenario(tmp_path: Path, fmu: Path, body: str = "", name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(body + f'[experiment]\nstart = 0.0\nstop = 0.2\nstep = 0.1\n\n'
                           f'[components.m]\nfmu = "{fmu}"\n')
    return path


def run(path: Path, csv: Path, *options: str) -> list[str]:
    assert main(["run", str(path), "-o", str(csv), "--quiet", *options]) == 0
    return csv.read_text().splitlines()


def test_fmus_validate_with_fmpy(fmus):
    from fmpy.validation import validate_fmu

    for fmu in fmus.values():
        assert validate_fmu(str(fmu)) == []


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_every_output_is_recorded_by_default_with_exact_values(fmus, tmp_path, version):
    types, start, _ = cases(version)
    lines = run(scenario(tmp_path, fmus[version]), tmp_path / "out.csv")
    assert lines[0] == "time," + ",".join(f"m.{t}_output" for t in types)
    assert lines[1:] == [f"{t}," + ",".join(start) for t in ("0", "0.1", "0.2")]


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_set_reaches_every_type_exactly(fmus, tmp_path, version):
    types, _, values = cases(version)
    options = [a for t in types for a in ("--set", f"m.{t}_input={values[t][0]}")]
    lines = run(scenario(tmp_path, fmus[version]), tmp_path / "out.csv", *options)
    assert lines[1] == "0," + ",".join(values[t][1] for t in types)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("isolate", [False, True])
def test_connections_events_and_parameters_round_trip(fmus, tmp_path, version, isolate):
    """a.T_output -> b.T_input for every type; an event at 0.1 s changes a's inputs (TOML values);
    parameters of every type are set from TOML and read back from b; b may run in its own process."""
    types, start, values = cases(version)
    toml = {"Float32": "0.3", "Float64": "-2.5e-7", "Real": "-2.5e-7", "Int8": "127", "UInt8": "0",
            "Int16": "32767", "UInt16": "1", "Int32": "2147483647", "Integer": "2147483647", "UInt32": "7",
            "Int64": "9223372036854775807", "UInt64": "12345678901234567890", "Boolean": "true",
            "String": '"x,y"', "Binary": '"cafe"', "Enumeration": '"Option3"' if version == "3.0" else "2"}
    csv_of = dict(values, Enumeration=("", "3" if version == "3.0" else "2"), Boolean=("", "1"))
    connections = ",\n".join(f'  "a.{t}_output -> b.{t}_input"' for t in types)
    sets = ", ".join(f'{t}_input = {toml[t]}' for t in types)
    params = ", ".join(f'{t}_parameter = {toml[t]}' for t in types)
    fmu = fmus[version]
    path = tmp_path / "s.toml"
    path.write_text(f"connections = [\n{connections}\n]\n\n[experiment]\nstart = 0.0\nstop = 0.2\nstep = 0.1\n\n"
                    f'[components.a]\nfmu = "{fmu}"\n\n'
                    f'[components.b]\nfmu = "{fmu}"\nisolate = {str(isolate).lower()}\nparameters = {{ {params} }}\n\n'
                    f"[output]\nvariables = [\"b.*\", " + ", ".join(f'"b.{t}_parameter"' for t in types) + "]\n\n"
                    f"[[events]]\ntime = 0.1\nset = {{ a = {{ {sets} }} }}\n")
    lines = run(path, tmp_path / "out.csv")
    assert lines[0] == "time," + ",".join(f"b.{t}_output" for t in types) + "," + \
        ",".join(f"b.{t}_parameter" for t in types)
    new = [csv_of[t][1] for t in types]
    assert lines[1:] == ["0," + ",".join(start + new), "0.1," + ",".join(start + new),
                         "0.2," + ",".join(new + new)]


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_dataframe_has_one_dtype_per_column(fmus, version):
    from cosim.master.execution import Execution
    from cosim.master.algorithm import Experiment
    from cosim.fmi.cosimulation import FMUComponent
    from cosim.core.system import System

    system = System()
    system.add(FMUComponent("m", fmus[version]))
    df = Execution(system, Experiment(0.0, 0.2, 0.1)).run()
    expected = {"Float32": "float32", "Float64": "float64", "Real": "float64", "Int8": "int8", "UInt8": "uint8",
                "Int16": "int16", "UInt16": "uint16", "Int32": "int32", "Integer": "int32", "UInt32": "uint32",
                "Int64": "int64", "UInt64": "uint64", "Boolean": "bool", "String": "object", "Binary": "object",
                "Enumeration": "int64"}
    types = cases(version)[0]
    dtypes = {c: str(df[c].dtype) for c in df.columns}
    assert dtypes.pop("m.String_output") in ("object", "str")     # pandas 3 infers its string dtype
    assert dtypes == {"time": "float64", **{f"m.{t}_output": expected[t] for t in types if t != "String"}}
    assert df["m.UInt64_output" if version == "3.0" else "m.Integer_output"].iloc[-1] == (
        2 ** 64 - 1 if version == "3.0" else -2 ** 31)
    assert df["m.String_output"].tolist() == ['a, "quoted" text'] * 3
    assert df["m.Boolean_output"].tolist() == [False] * 3
    if version == "3.0":
        assert df["m.Binary_output"].tolist() == [b"\x00\x01\xff"] * 3
        assert df["m.Float32_output"].iloc[0] == np.float32(0.1)


def test_mapped_names_keep_the_types(fmus, tmp_path):
    path = scenario(tmp_path, fmus["3.0"])
    path.write_text(path.read_text()
                    + 'map = { flag = "Boolean_output", small = "UInt8_output", text = "String_output" }\n'
                    '\n[output]\nvariables = ["m.flag", "m.small", "m.text"]\n')
    assert run(path, tmp_path / "out.csv")[1] == '0,0,255,"a, ""quoted"" text"'


def test_int64_to_uint8_connection_is_refused_naming_both_ends(fmus, tmp_path, capsys):
    fmu = fmus["3.0"]
    path = tmp_path / "s.toml"
    path.write_text(f'connections = ["a.Int64_output -> b.UInt8_input"]\n[experiment]\nstop = 0.2\nstep = 0.1\n'
                    f'[components.a]\nfmu = "{fmu}"\n[components.b]\nfmu = "{fmu}"\n')
    for command in ("run", "validate"):
        assert main([command, str(path)]) == 2
        err = capsys.readouterr().err
        assert "a.Int64_output is Int64, b.UInt8_input is UInt8" in err, err


BAD_SET = [
    ("3.0", "m.Boolean_input=false", None),
    ("3.0", "m.Boolean_input=0", None),
    ("3.0", "m.Boolean_input=no", "--set m.Boolean_input=no: m.Boolean_input is Boolean; 'no' is not true or false"),
    ("3.0", "m.Boolean_input=2.7", "m.Boolean_input is Boolean; 2.7 is not true or false"),
    ("3.0", "m.Int32_input=1e10", "--set m.Int32_input=1e10: m.Int32_input is Int32; 10000000000.0 is not a whole "
                                  "number in [-2147483648, 2147483647]"),
    ("3.0", "m.UInt8_input=256", "m.UInt8_input is UInt8; 256 is not a whole number in [0, 255]"),
    ("3.0", "m.Int8_input=1.5", "m.Int8_input is Int8; 1.5 is not a whole number in [-128, 127]"),
    ("3.0", "m.UInt64_input=18446744073709551616", "is not a whole number in [0, 18446744073709551615]"),
    ("3.0", "m.Float64_input=nan", "m.Float64_input is Float64; nan is not a finite number"),
    ("3.0", "m.Float64_input=1e400", "m.Float64_input is Float64; inf is not a finite number"),
    ("3.0", "m.Float32_input=1e39", "m.Float32_input is Float32; 1e+39 is not a finite number in [-3.402823e+38"),
    ("3.0", "m.Enumeration_input=4", "m.Enumeration_input is Enumeration; 4 is not one of Option1 (1), "
                                     "Option2 (2), Option3 (3)"),
    ("3.0", "m.Enumeration_input=Option9", "'Option9' is not one of Option1 (1), Option2 (2), Option3 (3)"),
    ("3.0", "m.Binary_input=xyz", "m.Binary_input is Binary; 'xyz' is not bytes or a hex string"),
    ("2.0", "m.Boolean_input=yes", "m.Boolean_input is Boolean; 'yes' is not true or false"),
    ("2.0", "m.Integer_input=3000000000", "m.Integer_input is Int32; 3000000000 is not a whole number"),
    ("2.0", "m.Enumeration_input=0", "m.Enumeration_input is Enumeration; 0 is not one of Option1 (1)"),
    ("2.0", "m.Real_input=abc", "--set m.Real_input=abc: m.Real_input is Float64; 'abc' is not a finite number"),
    ("2.0", "m.Real_input", "--set m.Real_input: malformed; it must read component.variable=value"),
    ("2.0", "m=1", "--set m=1: malformed; it must read component.variable=value"),
]


@pytest.mark.parametrize("version, option, message", BAD_SET)
def test_set_values_are_converted_strictly(fmus, tmp_path, capsys, version, option, message):
    path = scenario(tmp_path, fmus[version])
    for command in ("validate", "run"):
        code = main([command, str(path), "--set", option] + (["-o", str(tmp_path / "o.csv"), "--quiet"]
                                                              if command == "run" else []))
        err = capsys.readouterr().err
        if message is None:
            assert code == 0, err
        else:
            assert code == 2 and message in err, err
            assert str(path) not in err


def test_boolean_false_on_the_command_line_is_false(fmus, tmp_path):
    path = scenario(tmp_path, fmus["3.0"])
    path.write_text(path.read_text()
                    + 'parameters = { Boolean_input = true }\n[output]\nvariables = ["m.Boolean_output"]\n')
    assert run(path, tmp_path / "a.csv")[1] == "0,1"
    assert run(path, tmp_path / "b.csv", "--set", "m.Boolean_input=false")[1] == "0,0"
    assert run(path, tmp_path / "c.csv", "--set", "m.Boolean_input=0")[1] == "0,0"


@pytest.mark.parametrize("version, assignment, message", [
    ("3.0", "Int32_parameter = 3000000000", "parameters: m.Int32_parameter is Int32; 3000000000 is not a whole number"),
    ("3.0", "Boolean_parameter = 1", "parameters: m.Boolean_parameter is Boolean; 1 is not true or false"),
    ("3.0", 'Boolean_parameter = "false"', "m.Boolean_parameter is Boolean; 'false' is not true or false"),
    ("3.0", "Int8_parameter = 2.5", "m.Int8_parameter is Int8; 2.5 is not a whole number in [-128, 127]"),
    ("3.0", "Float64_parameter = nan", "m.Float64_parameter is Float64; nan is not a finite number"),
    ("3.0", "String_parameter = 3", "m.String_parameter is String; 3 is not any text"),
    ("2.0", 'Enumeration_parameter = "Option7"', "'Option7' is not one of Option1 (1), Option2 (2), Option3 (3)"),
])
def test_toml_parameters_are_converted_strictly(fmus, tmp_path, capsys, version, assignment, message):
    path = scenario(tmp_path, fmus[version])
    path.write_text(path.read_text() + f"parameters = {{ {assignment} }}\n")
    for command in ("validate", "run"):
        assert main([command, str(path)]) == 2
        err = capsys.readouterr().err
        assert message in err and str(path) in err, err


def test_event_values_are_converted_strictly(fmus, tmp_path, capsys):
    path = scenario(tmp_path, fmus["3.0"])
    path.write_text(path.read_text() + '[[events]]\ntime = 0.1\nset = { m = { UInt16_input = 70000 } }\n')
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 2
    assert "events[0]: m.UInt16_input is UInt16; 70000 is not a whole number in [0, 65535]" in capsys.readouterr().err


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_ssp_export_and_import_keep_every_type(fmus, tmp_path, version):
    types, _, values = cases(version)
    toml = {"Float32": "0.3", "Float64": "-2.5e-7", "Real": "-2.5e-7", "Int8": "127", "UInt8": "0",
            "Int16": "32767", "UInt16": "1", "Int32": "2147483647", "Integer": "2147483647", "UInt32": "7",
            "Int64": "9223372036854775807", "UInt64": "12345678901234567890", "Boolean": "true",
            "String": '"x"', "Binary": '"cafe"', "Enumeration": "3" if version == "3.0" else "2"}
    path = scenario(tmp_path, fmus[version])
    path.write_text(path.read_text() + "parameters = { " + ", ".join(f"{t}_input = {toml[t]}" for t in types) + " }\n")
    direct = run(path, tmp_path / "direct.csv")
    row = dict(zip(direct[0].split(","), direct[1].split(",")))
    csv_of = dict(values, Enumeration=("", "3" if version == "3.0" else "2"), Boolean=("", "1"), String=("", "x"))
    assert {t: row[f"m.{t}_output"] for t in types} == {t: csv_of[t][1] for t in types}
    for ssv in ([], ["--ssv"]):
        ssp = tmp_path / f"m{len(ssv)}.ssp"
        assert main(["export-ssp", str(path), "-o", str(ssp), *ssv]) == 0
        assert run(ssp, tmp_path / f"ssp{len(ssv)}.csv") == direct
    flag = "m.Boolean_input"
    changed = run(ssp, tmp_path / "set.csv", "--set", f"{flag}=0")
    assert dict(zip(changed[0].split(","), changed[1].split(",")))["m.Boolean_output"] == "0"
    assert main(["run", str(ssp), "--set", f"{flag}=maybe"]) == 2


def test_clock_and_unsupported_types_are_refused_clearly():
    from cosim.core.variables import TYPES, Variable

    assert [t for t, info in TYPES.items() if info.fmi2 is None] == ["Float32", "Int8", "UInt8", "Int16", "UInt16",
                                                                       "UInt32", "Int64", "UInt64", "Binary", "Clock"]
    assert Variable("x", 1, type="Real").type == "Float64"
    assert Variable("x", 1, type="Integer").type == "Int32"
    with pytest.raises(ValueError, match="type 'Double' is not an FMI type"):
        Variable("x", 1, type="Double")


class Wrong(PythonComponent):
    """Outputs a value of the wrong kind at the first step: text for a Float64 or for an Int32 output."""

    def __init__(self, name: str, which: str = "y") -> None:
        super().__init__(name)
        self.which = which
        self.declare("y", "output", 0.0)
        self.declare("n", "output", 0)
        self.declare("tick", "output", False, type="Clock")

    def do_step(self, t: float, h: float) -> None:
        setattr(self, self.which, "abc")


def _system(*components):
    from cosim.core.system import System

    system = System()
    for c in components:
        system.add(c)
    return system


@pytest.mark.parametrize("which, message", [
    ("y", "component 'w' produced a value that is not a number for a Float64/Float32 output: y = 'abc'"),
    ("n", "cannot record w.n (Int32): the value 'abc' is not of that type"),
])
def test_a_value_that_cannot_be_recorded_names_component_and_variable(tmp_path, which, message):
    from cosim.master.algorithm import Experiment
    from cosim.core.errors import ComponentError
    from cosim.master.execution import Execution

    execution = Execution(_system(Wrong("w", which)), Experiment(0.0, 0.2, 0.1), csv=tmp_path / "o.csv")
    with pytest.raises(ComponentError) as info:
        execution.execute()
    assert message in str(info.value)


def test_clock_variables_are_not_recorded_by_default_and_cannot_be_connected():
    from cosim.core.errors import ConfigError

    class Sink(PythonComponent):
        def __init__(self, name: str) -> None:
            super().__init__(name)
            self.declare("tick", "input", False, type="Clock")

        def do_step(self, t: float, h: float) -> None:
            pass

    from cosim.master.algorithm import Experiment
    from cosim.master.execution import Execution

    system = _system(Wrong("w"), Sink("s"))
    assert system.all_outputs() == [("w", "y"), ("w", "n")]
    system.connect("w.tick", "s.tick")   # clocks connect in FMI 3.0 event mode only (tests/master/test_clocks.py)
    with pytest.raises(ConfigError, match="w.tick -> s.tick: a clock connection needs both FMUs in event mode"):
        Execution(system, Experiment(0.0, 0.2, 0.1))
    assert system.expand(["w.*"]) == [("w", "y"), ("w", "n")]
    with pytest.raises(ConfigError, match="w.tick is a Clock; clocks cannot be recorded"):
        system.expand(["w.tick"])


def test_fmi2_to_fmi3_and_python_components_connect_by_type(fmus, tmp_path):
    """FMI 2.0 Real/Integer/Boolean/String/Enumeration outputs drive the FMI 3.0 Float64/Int32/Boolean/
    String/Enumeration inputs (C int Booleans become C bools), and a Python component feeds and reads
    the same types through its lists."""
    from cosim.master.algorithm import Experiment
    from cosim.master.execution import Execution
    from cosim.fmi.cosimulation import FMUComponent

    class Source(PythonComponent):
        def __init__(self, name: str) -> None:
            super().__init__(name)
            self.declare("n", "output", 7, type="Int64")
            self.declare("flag", "output", True)
            self.declare("text", "output", "from python")

        def do_step(self, t: float, h: float) -> None:
            self.n += 1
            self.flag = not self.flag

    class Sink(PythonComponent):
        def __init__(self, name: str) -> None:
            super().__init__(name)
            self.declare("n", "input", 0, type="Int64")
            self.declare("flag", "input", False)
            self.declare("text", "input", "")
            self.declare("seen", "output", "")

        def do_step(self, t: float, h: float) -> None:
            self.seen = f"{self.n}/{self.flag}/{self.text}"

    system = _system(FMUComponent("a", fmus["2.0"], parameters={"Boolean_input": True, "Enumeration_input": 3}),
                     FMUComponent("b", fmus["3.0"]), Source("py"), Sink("sink"))
    for src, dst in (("Real", "Float64"), ("Integer", "Int32"), ("Boolean", "Boolean"), ("String", "String"),
                     ("Enumeration", "Enumeration")):
        system.connect(f"a.{src}_output", f"b.{dst}_input")
    system.connect("py.n", "b.Int64_input")
    system.connect("b.Int64_output", "sink.n")
    system.connect("a.Boolean_output", "sink.flag")
    system.connect("a.String_output", "sink.text")
    record = ["b.Float64_output", "b.Int32_output", "b.Boolean_output", "b.String_output", "b.Enumeration_output",
              "b.Int64_output", "sink.seen"]
    df = Execution(system, Experiment(0.0, 0.2, 0.1), record=record).run()
    assert df["b.Float64_output"].tolist() == [0.1] * 3
    assert df["b.Int32_output"].tolist() == [-2 ** 31] * 3
    assert df["b.Boolean_output"].tolist() == [True] * 3
    assert df["b.String_output"].tolist() == ['a, "quoted" text'] * 3
    assert df["b.Enumeration_output"].tolist() == [3] * 3
    assert df["b.Int64_output"].tolist() == [7, 8, 9]
    assert df["sink.seen"].tolist() == ["", '8/True/a, "quoted" text', '9/True/a, "quoted" text']


def test_export_fmu_refuses_a_type_fmi2_cannot_hold(tmp_path):
    pytest.importorskip("pythonfmu")
    from cosim.core.errors import ConfigError
    from cosim.formats.fmu_export import export_component

    module = tmp_path / "wide.py"
    module.write_text("from cosim.core.python_component import PythonComponent\n\n\nclass Wide(PythonComponent):\n"
                      "    def __init__(self, name):\n        super().__init__(name)\n"
                      "        self.declare('n', 'output', 0, type='Int64')\n\n"
                      "    def do_step(self, t, h):\n        pass\n")
    with pytest.raises(ConfigError, match="variable 'n' is Int64; an exported FMU"):
        export_component(f"{module}:Wide", tmp_path / "wide.fmu")
