"""Bad input is exit 2 with a message naming the option or key, never an internal error, a destroyed input or a
run with wrapped times: `-o` naming an input file, `[output] precision` out of range, a string where a boolean
goes (every boolean key), a step count beyond what a run can count, `parameters = 3`, `--timeout inf`, a sweep
`seed = -1`, an output file that cannot be written."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from cosim.cli import main
from paths import TESTS

PYCOMPS = (TESTS / "pycomps.py").as_posix()
BASE = ('connections = ["src.y -> lag.u"]\n[experiment]\nstop = 0.05\nstep = 0.01\n{experiment}'
        f'[components.src]\nclass = "{PYCOMPS}:Constant"\n{{src}}'
        f'[components.lag]\nclass = "{PYCOMPS}:ExactLag"\n{{lag}}{{tail}}')


def scenario(tmp_path: Path, experiment: str = "", src: str = "", lag: str = "", tail: str = "") -> Path:
    path = tmp_path / "s.toml"
    path.write_text(BASE.format(experiment=experiment, src=src, lag=lag, tail=tail))
    return path


def exit_2(capsys, *argv: str) -> str:
    code = main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and "internal error" not in err and "Traceback" not in err, err
    return err


# -o never names an input ---------------------------------------------------------------------------------
@pytest.mark.parametrize("target", ["scenario", "config", "fmu", "data", "module"])
def test_an_output_file_naming_an_input_is_refused_and_the_input_is_untouched(target, tmp_path, build_test_fmu,
                                                                               capsys):
    fmu = shutil.copy(build_test_fmu("gain"), tmp_path / "model.fmu")
    (tmp_path / "data.csv").write_text("time,v\n0,1\n1,2\n")
    (tmp_path / "lag.toml").write_text(f'class = "{PYCOMPS}:ExactLag"\n')
    shutil.copy(TESTS / "pycomps.py", tmp_path / "comps.py")
    path = tmp_path / "s.toml"
    path.write_text('[experiment]\nstop = 0.05\nstep = 0.01\n[components.g]\nfmu = "model.fmu"\n'
                    '[components.d]\nsource = "data.csv"\n[components.lag]\nconfig = "lag.toml"\n'
                    '[components.c]\nclass = "comps.py:Constant"\n')
    victim = {"scenario": path, "config": tmp_path / "lag.toml", "fmu": Path(fmu), "data": tmp_path / "data.csv",
              "module": tmp_path / "comps.py"}[target]
    before = victim.read_bytes()
    err = exit_2(capsys, "run", str(path), "-o", str(victim), "--quiet")
    assert f"-o {victim}: is an input file" in err
    assert victim.read_bytes() == before


def test_an_output_file_naming_the_ssp_package_or_an_fmu_in_its_folder_is_refused(tmp_path, build_test_fmu, capsys):
    scenario = tmp_path / "g.toml"
    scenario.write_text('[experiment]\nstop = 0.1\nstep = 0.01\n[components.g]\n'
                        f'fmu = "{build_test_fmu("gain").as_posix()}"\n')
    ssp = tmp_path / "g.ssp"
    assert main(["export-ssp", str(scenario), "-o", str(ssp)]) == 0
    before = ssp.read_bytes()
    assert "is an input file" in exit_2(capsys, "run", str(ssp), "-o", str(ssp), "--quiet")
    assert ssp.read_bytes() == before
    folder = tmp_path / "unpacked"
    shutil.unpack_archive(ssp, folder, "zip")
    fmu = next((folder / "resources").glob("*.fmu"))
    before = fmu.read_bytes()
    assert "is an input file" in exit_2(capsys, "run", str(folder), "-o", str(fmu), "--quiet")
    assert fmu.read_bytes() == before


def test_an_export_never_overwrites_its_input(tmp_path, build_test_fmu, capsys):
    fmu = shutil.copy(build_test_fmu("gain"), tmp_path / "gain.fmu")
    scenario = tmp_path / "g.toml"
    scenario.write_text('[experiment]\nstop = 0.1\nstep = 0.01\n[components.g]\nfmu = "gain.fmu"\n')
    shutil.copy(TESTS / "pycomps.py", tmp_path / "comps.py")
    before = {p: p.read_bytes() for p in (Path(fmu), scenario, tmp_path / "comps.py")}
    assert "is an input file" in exit_2(capsys, "export-ssp", str(scenario), "-o", str(fmu))
    assert "is an input file" in exit_2(capsys, "export-ssp", str(scenario), "-o", str(scenario))
    assert "is an input file" in exit_2(capsys, "export-fmu", f"{tmp_path / 'comps.py'}:Constant", "-o",
                                        str(tmp_path / "comps.py"))
    assert all(p.read_bytes() == data for p, data in before.items())


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_an_output_file_that_is_a_link_to_an_input_is_refused(link, tmp_path, capsys):
    path = scenario(tmp_path)
    alias = tmp_path / "out.csv"
    (os.symlink if link == "symlink" else os.link)(path, alias)
    before = path.read_bytes()
    assert "is an input file" in exit_2(capsys, "run", str(path), "-o", str(alias), "--quiet")
    assert path.read_bytes() == before


def test_output_csv_naming_the_scenario_is_refused(tmp_path, capsys):
    path = scenario(tmp_path, tail='[output]\ncsv = "s.toml"\n')
    before = path.read_bytes()
    assert "[output] csv" in exit_2(capsys, "run", str(path), "--quiet")
    assert path.read_bytes() == before


# [output] precision -------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["-1", "0", "18", "1.5", "true", "1000000000"])
def test_precision_outside_1_to_17_is_an_error(value, tmp_path, capsys):
    path = scenario(tmp_path, tail=f"[output]\nprecision = {value}\n")
    err = exit_2(capsys, "validate", str(path))
    assert "[output] precision must be a whole number of significant digits from 1 to 17" in err, err


# booleans --------------------------------------------------------------------------------------------------
BOOLEANS = {   # key: (where it goes, the words of the message)
    "validate": ({"lag": 'validate = "no"\n'}, "[components.lag]: validate must be true or false"),
    "isolate": ({"lag": 'isolate = "no"\n'}, "[components.lag]: isolate must be true or false"),
    "experiment isolate": ({"experiment": 'isolate = "no"\n'}, "[experiment] isolate must be true or false"),
    "strict_fixed_step": ({"experiment": 'strict_fixed_step = "no"\n'}, "strict_fixed_step must be true or false"),
    "native": ({"experiment": 'native = "no"\n'}, "[experiment] native must be true or false"),
    "coupling iterate": ({"experiment": 'coupling = { iterate = "no" }\n'}, "iterate must be true or false"),
}


@pytest.mark.parametrize("key", BOOLEANS)
def test_a_string_where_a_boolean_goes_is_an_error_naming_the_key(key, tmp_path, capsys):
    where, words = BOOLEANS[key]
    (tmp_path / "s.toml").write_text(BASE.format(**{"experiment": "", "src": "", "lag": "", "tail": "", **where}))
    assert words in exit_2(capsys, "validate", str(tmp_path / "s.toml"))


def test_a_data_source_repeat_string_is_an_error(tmp_path, capsys):
    (tmp_path / "d.csv").write_text("time,v\n0,1\n1,2\n")
    (tmp_path / "s.toml").write_text('[experiment]\nstop = 0.05\nstep = 0.01\n[components.d]\nsource = "d.csv"\n'
                                     'repeat = "no"\n')
    assert "repeat must be true or false" in exit_2(capsys, "validate", str(tmp_path / "s.toml"))


# the time grid ------------------------------------------------------------------------------------------
def test_a_step_count_beyond_what_a_run_can_count_is_refused_not_wrapped(tmp_path, capsys):
    path = scenario(tmp_path)
    path.write_text(path.read_text().replace("stop = 0.05\nstep = 0.01", "stop = 1e-280\nstep = 1e-300"))
    for command in ("validate", "run"):
        err = exit_2(capsys, command, str(path), *(["-o", str(tmp_path / "o.csv")] if command == "run" else []))
        assert "stop - start = 1e-280 s in steps of 1e-300 s is 1e+20 steps, more than a run can count" in err, err
    assert not (tmp_path / "o.csv").exists()


# values of the wrong kind ------------------------------------------------------------------------------
@pytest.mark.parametrize("text, words", [
    (BASE.format(experiment="", src="parameters = 3\n", lag="", tail=""),
     "[components.src]: parameters must be a table"),
    (BASE.format(experiment="", src="", lag="", tail="[[events]]\ntime = 0.01\nset = 3\n"),
     "events[0] must be a table"),
    ("components = 3\n", "[components] must be a table"),
])
def test_a_value_of_the_wrong_kind_is_exit_2_naming_the_key(text, words, tmp_path, capsys):
    (tmp_path / "s.toml").write_text(text)
    assert words in exit_2(capsys, "validate", str(tmp_path / "s.toml"))


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "0", "-1"])
def test_run_timeout_must_be_positive_and_finite(value, tmp_path, capsys):
    err = exit_2(capsys, "run", str(scenario(tmp_path)), "-o", str(tmp_path / "o.csv"), f"--timeout={value}")
    assert f"--timeout {float(value)!r}: give a positive, finite number of seconds" in err


def test_a_negative_sweep_seed_is_exit_2_naming_the_key(tmp_path, capsys):
    sweep = tmp_path / "sw.toml"
    sweep.write_text(f'scenario = "{scenario(tmp_path).as_posix()}"\n[random]\nsamples = 2\nseed = -1\n'
                     '[random.parameters]\n"lag.T" = { distribution = "uniform", low = 0.1, high = 1.0 }\n')
    err = exit_2(capsys, "sweep", str(sweep), "-o", str(tmp_path / "out"), "--quiet")
    assert "[random] seed must be a whole number >= 0, not -1" in err


@pytest.mark.skipif(not Path("/sys").is_dir(), reason="needs a read-only file system (Linux /sys)")
def test_an_output_file_that_cannot_be_written_is_exit_2_naming_it(tmp_path, capsys):
    target = Path("/sys/cosim-test-out.csv")
    try:
        target.open("w").close()
        pytest.skip("/sys is writable here")
    except OSError:
        pass
    err = exit_2(capsys, "run", str(scenario(tmp_path)), "-o", str(target), "--quiet")
    assert str(target) in err and "Permission denied" in err
