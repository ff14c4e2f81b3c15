"""Without [experiment] (or without some of its keys), start, stop and step come from the FMUs'
DefaultExperiment, as FMPy does, with a note; an error only when nothing gives them.

tests/fmus/stopper declares start 0, stop 1, step 0.01; tests/fmus/counter start 0, stop 1, step 0.1;
tests/fmus/sampler start 0, stop 0.1, step 0.01.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from cosim.cli import main
from cosim.formats.load import load_scenario
from paths import TESTS

PYCOMPS = TESTS / "pycomps.py"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_no_experiment_takes_the_fmus_default(tmp_path, build_test_fmu):
    fmu = build_test_fmu("stopper", "2.0")
    sc = load_scenario(_write(tmp_path, f'[components.m]\nfmu = "{fmu}"\nparameters = {{ t_stop = 5.0 }}\n'))
    exp = sc.experiment
    assert (exp.start, exp.stop, exp.step) == (0.0, 1.0, 0.01)
    assert sc.notes == [f"experiment: {k} s from the DefaultExperiment of m ([experiment] does not give it)"
                        for k in ("start = 0", "stop = 1", "step = 0.01")]
    df = sc.execution(csv=False).run()
    assert len(df) == 101 and df["time"].iloc[-1] == pytest.approx(1.0)


def test_given_keys_keep_their_meaning(tmp_path, build_test_fmu):
    fmu = build_test_fmu("stopper", "3.0")
    sc = load_scenario(_write(tmp_path, f'[experiment]\nstop = 0.5\n[components.m]\nfmu = "{fmu}"\n'))
    assert (sc.experiment.start, sc.experiment.stop, sc.experiment.step) == (0.0, 0.5, 0.01)
    assert [n.split(" s ")[0] for n in sc.notes] == ["experiment: start = 0", "experiment: step = 0.01"]


def test_fmus_that_disagree_give_the_latest_stop_and_the_smallest_step(tmp_path, build_test_fmu):
    text = (f'[components.a]\nfmu = "{build_test_fmu("counter", "2.0")}"\n'
            f'[components.b]\nfmu = "{build_test_fmu("sampler", "3.0")}"\n')
    sc = load_scenario(_write(tmp_path, text))
    assert (sc.experiment.stop, sc.experiment.step) == (1.0, 0.01)
    assert "stop = 1 s from the DefaultExperiment of a" in sc.notes[1]
    assert "step = 0.01 s from the DefaultExperiment of b" in sc.notes[2]


def test_the_note_is_printed_by_run(tmp_path, capsys, build_test_fmu):
    fmu = build_test_fmu("counter", "2.0")
    path = _write(tmp_path, f'[components.m]\nfmu = "{fmu}"\n')
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "note: experiment: step = 0.1 s from the DefaultExperiment of m" in out
    assert "10 steps" in out


def test_nothing_gives_a_step_is_a_clear_error(tmp_path, capsys):
    path = _write(tmp_path, f'[experiment]\nstop = 1.0\n[components.c]\nclass = "{PYCOMPS}:Constant"\n')
    for command in ("validate", "run"):
        assert main([command, str(path)]) == 2
        err = capsys.readouterr().err
        assert "[experiment] has no step and no FMU's DefaultExperiment gives a stepSize" in err
