"""Integer, Boolean and String through an FMU made by another tool: a PythonFMU 0.7 slave
(tests/pythonfmu_slaves/typed_slave.py) between two of our all-types FMI 2.0 FMUs.

Runs that load a PythonFMU FMU in process go to a child process (tests/interop_tools.isolated): such
processes may abort in glibc at exit. PythonFMU 0.7 leaves out ModelStructure/InitialUnknowns, which
fmpy's validation reports, so the scenario loads it with validate = false.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from interop_tools import isolated
from raw_fmus import build_all_types

pytest.importorskip("pythonfmu")
from paths import TESTS

SLAVE = TESTS / "pythonfmu_slaves" / "typed_slave.py"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("pythonfmu_types")
    return {"c": build_all_types("2.0", out), "py": Path(FmuBuilder.build_FMU(SLAVE, dest=out))}


def _run(scenario: str, csv: str) -> tuple[int, str]:
    from cosim.cli import main

    code = main(["run", scenario, "-o", csv, "--quiet"])
    return code, Path(csv).read_text()


@pytest.mark.parametrize("isolate", [False, True])
def test_integer_boolean_string_round_trip_through_a_pythonfmu_slave(fmus, tmp_path, isolate):
    path = tmp_path / "s.toml"
    path.write_text(f'''connections = [
  "a.Integer_output -> py.step_in", "a.Boolean_output -> py.flag_in", "a.String_output -> py.label_in",
  "py.count -> b.Integer_input", "py.flag_out -> b.Boolean_input", "py.label_out -> b.String_input",
]
[experiment]
stop = 0.2
step = 0.1

[components.a]
fmu = "{fmus['c']}"
parameters = {{ Integer_input = 5, Boolean_input = true, String_input = "go, go" }}

[components.py]
fmu = "{fmus['py']}"
validate = false
isolate = {str(isolate).lower()}
parameters = {{ gain = 0.5 }}

[components.b]
fmu = "{fmus['c']}"

[output]
variables = ["py.*", "b.Integer_output", "b.Boolean_output", "b.String_output"]
''')
    code, text = isolated(_run, str(path), str(tmp_path / "out.csv"))
    assert code == 0
    assert text.splitlines() == [
        "time,py.count,py.flag_out,py.label_out,py.scaled,b.Integer_output,b.Boolean_output,b.String_output",
        "0,0,1,none,0,0,1,none",
        '0.1,5,0,"go, go#5",2.5,5,0,"go, go#5"',
        '0.2,10,0,"go, go#10",5,10,0,"go, go#10"',
    ]
