"""`cosim validate` makes every check `cosim run` makes before its first step, so the two agree.

Every bad-input row of tests/test_scenario.py (BAD_INPUT) and tests/test_robustness.py (CASES) gives
the same exit code from validate as from run; rows that fail only while stepping (a crash at 0.5 s)
validate OK. Extra rows here fail only once the run is prepared or initialised, which validate used to
miss.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from patched_fmus import fixed_step_sampler
from app.test_robustness import CASES, scenario_text
from formats.test_scenario import BAD_INPUT

from cosim.cli import main

STRICT = "[experiment]\nstop = 0.02\nstep = 0.001\nstrict_fixed_step = true\n"
EXTRA = [
    # the FMU rejects a parameter in initialisation mode (model_fail): a component failure at t = 0
    ("init-rejects-parameter", '[experiment]\nstop = 0.1\nstep = 0.01\n[components.m]\nfmu = "{sampler}"\n'
     "parameters = { internal_step = -1.0 }\n", 1),
    # fixedInternalStepSize under strict_fixed_step: refused when the step is compiled
    ("strict-fixed-step", STRICT + '[components.m]\nfmu = "{fixed}"\n', 2),
]


def _codes(tmp_path: Path, text: str, args: list[str] = ()) -> tuple[int, int]:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    validate = main(["validate", str(path), *[a for a in args if a == "--isolate-all"]])
    run = main(["run", str(path), "-o", str(tmp_path / "out.csv"), "--quiet", *args])
    return validate, run


@pytest.mark.parametrize("text", [row[0] for row in BAD_INPUT], ids=[f"case{i}" for i in range(len(BAD_INPUT))])
def test_scenario_bad_input(tmp_path, capsys, text):
    (tmp_path / "lag.toml").write_text('class = "pycomps:ExactLag"\n')
    assert _codes(tmp_path, text) == (2, 2)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_robustness_rows(case, build_test_fmu, tmp_path, capsys):
    validate, run = _codes(tmp_path, scenario_text(case, build_test_fmu, tmp_path), case.args)
    assert run == case.code
    assert validate == (case.code if case.code == 2 else 0)


@pytest.mark.parametrize("id,text,code", EXTRA, ids=[e[0] for e in EXTRA])
def test_failures_found_only_when_the_run_is_prepared(id, text, code, build_test_fmu, tmp_path, capsys):
    fixed = fixed_step_sampler(build_test_fmu, tmp_path / "fixed_fmi3.fmu")
    text = text.replace("{sampler}", build_test_fmu("sampler", "2.0").as_posix()).replace("{fixed}", fixed.as_posix())
    assert _codes(tmp_path, text) == (code, code)
    err = capsys.readouterr().err
    assert err.count("error: ") == 2 and "Traceback" not in err


def test_validate_prints_the_notes(tmp_path, capsys, build_test_fmu):
    path = tmp_path / "s.toml"
    path.write_text(f'[components.m]\nfmu = "{build_test_fmu("counter", "2.0").as_posix()}"\n')
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert ": OK" in out and "note: experiment: step = 0.1 s from the DefaultExperiment of m" in out
