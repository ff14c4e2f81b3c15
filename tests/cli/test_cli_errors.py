"""The real `cosim` command on typical command-line mistakes: each names the option, exits 2, says what to change.

Also the --stop-time event drop, the wording of the run summary, and progress output in non-terminal logs.
"""
from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from paths import TESTS

COSIM = str(Path(sys.executable).parent / "cosim")

SCENARIO = f"""
connections = []

[experiment]
stop = 1.0
step = 0.01

[components.src]
class = "{TESTS / 'pycomps.py'}:Constant"
parameters = {{ value = 2.0 }}

[output]
csv = "../results/src.csv"

[[events]]
time = 0.3
set = {{ "src.value" = 5.0 }}
[[events]]
time = 0.8
set = {{ "src.value" = 7.0 }}
"""


def cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([COSIM, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    (tmp_path / "scen").mkdir()
    path = tmp_path / "scen" / "one.toml"
    path.write_text(SCENARIO)
    return path


def _bad(p: subprocess.CompletedProcess, *fragments: str) -> str:
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    err = p.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert "internal error" not in err and "Traceback" not in err
    for f in fragments:
        assert f in err, (f, err)
    return err


@pytest.mark.parametrize("value, fragments", [
    ("-1", ["--stop-time -1: must be after the start time 0 s"]),
    ("0.005", ["--stop-time 0.005:", "whole number of steps of 0.01 s", "--stop-time 0.01"]),
    ("inf", ["--stop-time inf: must be a finite number"]),
])
def test_stop_time_mistakes_name_the_option(scenario, value, fragments):
    err = _bad(cosim("run", scenario, "--stop-time", value, cwd=scenario.parent), *fragments)
    assert "[experiment]" not in err


def test_short_stop_time_drops_later_events_with_a_note(scenario, tmp_path):
    p = cosim("run", scenario, "--stop-time", "0.5", "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "note: --stop-time 0.5: dropped 1 event scheduled after it" in p.stdout
    assert "events[1] at 0.8 s" in p.stdout
    df = pd.read_csv(tmp_path / "results" / "src.csv")
    assert df["time"].iloc[-1] == pytest.approx(0.5)
    # the event at 0.3 s still applies: the constant is 2 before it, 5 after it
    assert df.loc[df["time"] < 0.29, "src.y"].eq(2.0).all()
    assert df.loc[df["time"] > 0.31, "src.y"].eq(5.0).all()


def test_summary_wording(scenario, tmp_path):
    p = cosim("run", scenario, "--stop-time", "0.01", "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    first, second = p.stdout.splitlines()[:2]
    assert "1 component, 0 connections" in first
    assert "1 step in" in second and "2 rows x 2 columns" in second
    # the CSV path is normalised ('scen/../results/src.csv' is shown as 'results/src.csv')
    assert "/../" not in second and second.endswith(os.path.join("results", "src.csv"))
    if "x real time" in second:        # timed runs only: a factor from a sub-10 ms wall time is noise
        factor = float(second.split("(")[1].split("x real time")[0])
        assert factor < 1e5


def test_no_progress_fragments_in_a_log(scenario, tmp_path):
    """stderr is a pipe here (a log file, CI): the progress bar must not write its redraws into it."""
    long = scenario.read_text().replace("step = 0.01", "step = 1e-5")
    scenario.write_text(long)
    p = cosim("run", scenario, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "\r" not in p.stderr and "step/s" not in p.stderr and "%|" not in p.stderr, p.stderr


def test_output_a_folder_or_under_a_file(scenario, tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    _bad(cosim("run", scenario, "-o", "adir", cwd=tmp_path), "-o adir: is a folder", "adir/out.csv")
    _bad(cosim("run", scenario, "-o", "afile/x.csv", cwd=tmp_path), "-o afile/x.csv: afile is a file, not a folder")
    _bad(cosim("export-ssp", scenario, "-o", "adir", cwd=tmp_path), "-o adir: is a folder")
    _bad(cosim("export-ssp", scenario, "-o", "afile/x.ssp", cwd=tmp_path), "afile is a file")
    _bad(cosim("export-fmu", f"{TESTS / 'pycomps.py'}:Constant", "-o", "afile/c.fmu", cwd=tmp_path), "afile is a file")
    _bad(cosim("sweep", TESTS.parent / "scenarios" / "paper_smc_2hz_gain_sweep.toml", "-o", "afile", cwd=tmp_path),
         "-o afile: is a file; give a folder")
    assert not list((tmp_path / "adir").iterdir())


def test_report_default_spec_found_from_another_folder(tmp_path):
    """Run from a folder without scenarios/: the default spec is found (the -o check after it is what fails)."""
    (tmp_path / "afile").write_text("x")
    err = _bad(cosim("report", "-o", "afile", cwd=tmp_path), "-o afile: is a file")
    assert "spec not found" not in err
    _bad(cosim("report", "nothere.toml", cwd=tmp_path), "report spec not found: 'nothere.toml'")


def test_wrong_kind_of_file_names_the_command(scenario, tmp_path):
    sweep = TESTS.parent / "scenarios" / "paper_smc_2hz_gain_sweep.toml"
    _bad(cosim("run", sweep, cwd=tmp_path), "is a sweep file", "cosim sweep")
    _bad(cosim("validate", sweep, cwd=tmp_path), "is a sweep file", "cosim sweep")
    _bad(cosim("sweep", scenario, cwd=tmp_path), "is a scenario", f"cosim run {scenario}")


def test_version_and_debug_after_the_sub_command(scenario, tmp_path):
    p = cosim("--version", cwd=tmp_path)
    assert p.returncode == 0 and p.stdout.startswith("cosim ") and p.stdout.split()[1][0].isdigit()
    p = cosim("validate", scenario, "--debug", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    p = cosim("inspect", "nothere.fmu", "--debug", cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" in p.stderr


def test_every_option_has_a_help_text():
    from cosim.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = [f"{name} {a.option_strings or a.dest}" for name, sp in sub.choices.items() for a in sp._actions
               if not a.help and a.dest != "help"]
    assert not missing, missing
    for name in ("run", "report", "inspect", "build-fmus"):
        text = sub.choices[name].format_help()
        assert "default" in text, name
    assert "--stop-time SECONDS" in sub.choices["run"].format_help()


def test_unit_mismatch_hint_in_python_syntax():
    """From Python the hint is a Python call; from a scenario file it is TOML (tests/test_scenario.py)."""
    from cosim import System
    from cosim.core.errors import ConfigError
    from pycomps import Clock, ExactLag

    system = System()
    system.add(Clock("clock"))
    system.add(ExactLag("lag"))
    with pytest.raises(ConfigError, match=r'system\.connect\("clock\.y", "lag\.u", gain=1e-3\)'):
        system.connect("clock.y", "lag.u")


def test_built_fmus_have_normal_permissions(tmp_path):
    from fmus.build import build_fmu

    old = os.umask(0o022)
    try:
        fmu = build_fmu(TESTS / "fmus" / "gain", "2.0", out_dir=tmp_path, force=True)
    finally:
        os.umask(old)
    assert stat.S_IMODE(fmu.stat().st_mode) == 0o644


def test_report_says_it_is_running_and_quiet_silences_it(tmp_path):
    from app.test_report import _spec

    spec = _spec(tmp_path)
    spec.write_text(spec.read_text().replace("figures = true", "figures = false"))
    p = cosim("report", spec, "-o", "out", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert f"report: running the scenarios of {spec} into out" in p.stderr
    assert "\r" not in p.stderr                     # no ticker in a log
    assert p.stdout.strip() == f"report: {os.path.join('out', 'report.md')}"
    p = cosim("report", spec, "-o", "out", "--quiet", cwd=tmp_path)
    assert p.returncode == 0 and p.stderr == "", p.stderr


def test_stop_time_on_an_ssp_names_the_option(tmp_path, build_test_fmu):
    lag = build_test_fmu("first_order_lag")
    (tmp_path / "s.toml").write_text(f'[experiment]\nstop = 0.1\nstep = 0.01\n[components.lag]\nfmu = "{lag}"\n')
    p = cosim("export-ssp", "s.toml", "-o", "s.ssp", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    _bad(cosim("run", "s.ssp", "--stop-time", "-1", cwd=tmp_path), "--stop-time -1: must be after the start time 0 s")
    p = cosim("run", "s.ssp", "--stop-time", "0.05", "-o", "s.csv", "--quiet", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert pd.read_csv(tmp_path / "s.csv")["time"].iloc[-1] == pytest.approx(0.05)


def test_sweep_log_has_messages_but_no_bar(scenario, tmp_path):
    sweep = tmp_path / "scen" / "sw.toml"
    sweep.write_text('scenario = "one.toml"\n[grid]\n"src.value" = [1.0, 2.0, 3.0]\n'
                     '[metrics]\nlast = "last(src.y)"\n')
    p = cosim("sweep", sweep, "-o", "sw", "--workers", "1", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "3 runs (3 ok, 0 failed)" in p.stdout
    assert "\r" not in p.stderr and "run/s" not in p.stderr, p.stderr
    p = cosim("sweep", sweep, "-o", "sw", "--workers", "1", cwd=tmp_path)
    assert "3 of 3 runs already finished" in p.stderr, p.stderr
    assert "\r" not in p.stderr
