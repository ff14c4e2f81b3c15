"""Wording of the real `cosim` command's messages: typos name the file and key, grammar, ranges, solver names."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from paths import TESTS

COSIM = str(Path(sys.executable).parent / "cosim")
CONST = f"{TESTS / 'pycomps.py'}:Constant"
LAG = f"{TESTS / 'pycomps.py'}:ExactLag"

BASE = f"""
connections = [CONN]

[experiment]
stop = 0.1
step = 0.01

[components.src]
class = "{CONST}"
parameters = PARAMS

[components.lag]
class = "{LAG}"

[output]
variables = OUT
"""


def validate(tmp_path: Path, text: str) -> subprocess.CompletedProcess:
    path = tmp_path / "w.toml"
    path.write_text(text)
    return subprocess.run([COSIM, "validate", path.name], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)


def scenario(conn: str = '"src.y -> lag.u"', params: str = "{ value = 1.0 }", out: str = '["lag.y"]',
             events: str = "") -> str:
    return BASE.replace("CONN", conn).replace("PARAMS", params).replace("OUT", out) + events


@pytest.mark.parametrize("text, expected", [
    (scenario(conn='"src.yy -> lag.u"'),
     "w.toml: connections[0]: component 'src' has no variable 'yy' (did you mean 'y'?)"),
    (scenario(out='["lag.yy"]'), "w.toml: [output] variables: component 'lag' has no variable 'yy'"),
    (scenario(events='[[events]]\ntime = 0.05\nset = { "src.valu" = 2.0 }\n'),
     "w.toml: events[0]: component 'src' has no variable 'valu' (did you mean 'value'?)"),
    (scenario(params="{ y = 1.0 }"), "src.y is an output and cannot be set"),
], ids=["connection", "output", "event", "an-output"])
def test_message(tmp_path, text, expected):
    p = validate(tmp_path, text)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert expected in p.stderr, p.stderr


def test_valid_scenario_passes(tmp_path):
    p = validate(tmp_path, scenario())
    assert p.returncode == 0, p.stderr
    assert "components (2)" in p.stdout


@pytest.mark.parametrize("method, ok", [("rk45", True), ("Radau", True), ("bdf", True), ("euler", False)])
def test_solver_names_ignore_case_and_list_once(tmp_path, method, ok):
    text = (f'[experiment]\nstop = 0.1\nstep = 0.01\n[components.shank]\nfmu = "builtin:shank"\n'
            f'interface = "model-exchange"\nsolver = {{ method = "{method}" }}\n')
    p = validate(tmp_path, text)
    if ok:
        assert p.returncode == 0, p.stderr
    else:
        assert p.returncode == 2
        assert "solver 'euler' is not one of CVODE:BDF, CVODE:Adams, LSODA, RK45, RK23, DOP853, Radau, BDF" in p.stderr
        assert p.stderr.count("RK45") == 1, p.stderr
