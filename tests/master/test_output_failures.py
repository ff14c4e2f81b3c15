"""A CSV that cannot be written is a failed run, never a success with a damaged file (issue 24, item 1): the error
names the file and the OS error, exit code 1, the file ends at its last complete row and holds exactly the rows the
message counts; a sweep records the run as failed and --retry-failed redoes it. The full disk is /dev/full and a file
size limit (RLIMIT_FSIZE, set in the child process only)."""
from __future__ import annotations

import re
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from paths import ROOT, TESTS

PYCOMPS = (TESTS / "pycomps.py").as_posix()
COSIM = [sys.executable, "-m", "cosim.cli"]


def _scenario(folder: Path, stop: float = 29.98) -> Path:
    """2,999 rows of a constant into a Python lag (the Python step and the compiled one write them alike)."""
    path = folder / "lag.toml"
    path.write_text(textwrap.dedent(f"""\
        connections = ["src.y -> lag.u"]
        [experiment]
        start = 0.0
        stop = {stop}
        step = 0.01
        [components.src]
        class = "{PYCOMPS}:Constant"
        parameters = {{ value = 2.0 }}
        [components.lag]
        class = "{PYCOMPS}:ExactLag"
        parameters = {{ T = 0.25 }}
        """))
    return path


def _limited(size: int):
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return limit


def _cosim(*args: str, limit: int | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*COSIM, *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          stdin=subprocess.DEVNULL, preexec_fn=_limited(limit) if limit else None)


@pytest.mark.parametrize("options", [[], ["--no-native"]], ids=["kernel", "python-step"])
def test_a_file_size_limit_is_an_error_and_the_csv_ends_at_its_last_complete_row(tmp_path, options):
    scenario = _scenario(tmp_path)
    clean = tmp_path / "clean.csv"
    assert _cosim("run", scenario, "-o", clean, "--quiet", *options).returncode == 0
    size = 15_000               # the 2,999 rows take about 37 kB: the limit falls inside a row of the second chunk
    assert clean.stat().st_size > 2 * size
    out = tmp_path / "out.csv"
    done = _cosim("run", scenario, "-o", out, "--quiet", *options, limit=size)
    assert done.returncode == 1, done.stderr
    assert f"error: file too large writing {out}" in done.stderr and "Traceback" not in done.stderr, done.stderr
    text = out.read_text()
    assert text.endswith("\n") and clean.read_text().startswith(text)       # whole rows, the clean run's
    rows = text.count("\n") - 1
    assert 0 < rows < 2999
    said = re.search(r"\((\d+) rows\)", done.stderr)
    assert said and int(said.group(1)) == rows, done.stderr
    assert f"{rows} rows computed before the failure" in done.stderr


def test_a_full_device_is_an_error_naming_the_file(tmp_path):
    done = _cosim("run", _scenario(tmp_path, stop=0.5), "-o", "/dev/full", "--quiet")
    assert done.returncode == 1, done.stderr
    assert "error: no space left on device writing /dev/full" in done.stderr and "Traceback" not in done.stderr


def test_execution_finish_raises_what_an_observer_finish_raises(tmp_path):
    """Execution.finish() no longer swallows an observer's error: the recorder's last chunk (a short run is all
    last chunk) on /dev/full raises OutputError, and the components are freed first."""
    from cosim.core.errors import OutputError
    from cosim.formats.load import load

    sc = load(_scenario(tmp_path, stop=0.5))
    execution = sc.execution(csv="/dev/full", keep=False)
    with pytest.raises(OutputError, match="no space left on device writing /dev/full"):
        execution.execute()
    assert execution._instantiated == []


def test_a_sweep_run_whose_csv_cannot_be_written_is_failed_and_retry_failed_redoes_it(tmp_path):
    _scenario(tmp_path)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('scenario = "lag.toml"\nper_run_csv = "all"\n[grid]\n"src.value" = [1.0, 2.0]\n'
                     '[metrics]\ny = "last(lag.y)"\n')
    out = tmp_path / "out"
    done = _cosim("sweep", sweep, "-o", out, "--workers", "1", "--quiet", limit=15_000)
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["status"]) == ["failed", "failed"], done.stdout + done.stderr
    assert summary["error"].str.contains("file too large writing").all()
    again = _cosim("sweep", sweep, "-o", out, "--workers", "1", "--quiet", "--retry-failed")
    assert again.returncode == 0, again.stderr
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["status"]) == ["ok", "ok"]
    assert list(summary["y"]) == pytest.approx([1.0, 2.0])
