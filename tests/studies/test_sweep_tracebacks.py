"""A failed run's traceback travels with its result row from the process that ran it (issue 12: workers send
their traceback with the error), and `cosim --debug sweep` shows it."""
from __future__ import annotations

import pytest

from cosim.cli import main
from cosim.studies.sweep import Sweep, run_sweep, shutdown_workers
from paths import TESTS

SCENARIO = f"""
[experiment]
start = 0.0
stop = 1.0
step = 0.1

[components.f]
class = "{(TESTS / 'pycomps.py').as_posix()}:Faulty"
"""


@pytest.fixture(scope="module", autouse=True)
def _stop_worker_pools():
    yield
    shutdown_workers()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failed_run_carries_the_traceback_of_its_process(tmp_path, workers):
    (tmp_path / "s.toml").write_text(SCENARIO)
    sweep = Sweep(tmp_path / "s.toml", grid={"f.fail_time": [0.35, 2.0, 0.55]})
    summary = run_sweep(sweep, out_dir=tmp_path / "out", workers=workers)
    assert list(summary["status"]) == ["failed", "ok", "failed"]
    tracebacks = summary.attrs["tracebacks"]
    assert sorted(tracebacks) == [0, 2]
    for case in (0, 2):
        text = tracebacks[case]
        assert text.startswith("Traceback (most recent call last):")
        assert "pycomps.py" in text and "RuntimeError: the model diverged" in text   # raised in the component
        assert "in run_case" in text                                                # caught in the worker
    assert "traceback" in (tmp_path / "out" / "runs.jsonl").read_text()            # kept in the journal


def test_debug_sweep_prints_the_workers_traceback(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENARIO)
    (tmp_path / "sw.toml").write_text('scenario = "s.toml"\n[grid]\n"f.fail_time" = [0.35]\n')
    for debug in ([], ["--debug"]):
        assert main([*debug, "sweep", str(tmp_path / "sw.toml"), "-o", str(tmp_path / f"o{len(debug)}"),
                     "--workers", "1", "--quiet"]) == 1
        captured = capsys.readouterr()
        assert "case 0 failed" in captured.out
        assert ("RuntimeError: the model diverged" in captured.err) == bool(debug)
