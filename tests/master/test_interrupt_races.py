"""Ctrl-C at many random moments of in-process runs (a signal sent to this process from a timer thread): the run
always raises KeyboardInterrupt, never finishes with a skipped step, and its CSV is a clean run's first rows, each
written once. On the native kernel with Python components called back (issue 23, defect 1: the signal used to land
in the ctypes callback, which skipped a step) and on the Python step (defect 3a: it used to land in the recorder's
chunk write, which then wrote the chunk again). The CLI's version of these checks is tests/cli/test_interrupts.py."""
from __future__ import annotations

import os
import random
import signal
import textwrap
import threading
from pathlib import Path

import pytest

from cosim.formats.load import load
from cosim.master.execution import ExecutionOptions
from paths import TESTS

PYCOMPS = (TESTS / "pycomps.py").as_posix()


@pytest.fixture(scope="module")
def scenario(build_test_fmu, tmp_path_factory) -> Path:
    """A Python ramp into a lag FMU and a Python lag: in the kernel, both Python components are called back."""
    lag = build_test_fmu("first_order_lag")
    path = tmp_path_factory.mktemp("races") / "ramp.toml"
    path.write_text(textwrap.dedent(f"""\
        connections = [{{ from = "src.y", to = "a.u", gain = 2.0 }}, {{ from = "a.y", to = "m.u", gain = 2.0 }}]
        [experiment]
        start = 0.0
        stop = 1000.0
        step = 0.001
        [components.src]
        class = "{PYCOMPS}:Clock"
        [components.a]
        fmu = "{lag.as_posix()}"
        parameters = {{ T = 0.5 }}
        [components.m]
        class = "{PYCOMPS}:ExactLag"
        parameters = {{ T = 0.3 }}
        """))
    return path


def _run(scenario: Path, csv: Path, native: bool, stop: float | None = None, after: float | None = None) -> bool:
    """One run (SIGINT `after` s into it); True when it was interrupted."""
    sc = load(scenario, stop_time=stop)
    # many chunk writes for the signal to land in
    execution = sc.execution(csv=csv, keep=False, options=ExecutionOptions(native=native, chunk_rows=200))
    timer = threading.Timer(after, os.kill, (os.getpid(), signal.SIGINT)) if after is not None else None
    try:
        if timer is not None:
            timer.start()
        execution.execute()
    except KeyboardInterrupt:
        return True
    finally:
        if timer is not None:
            timer.cancel()
            timer.join()
    return False


@pytest.mark.parametrize("native", [True, False], ids=["kernel-callbacks", "python-step"])
def test_ctrl_c_at_random_moments_never_skips_a_step_nor_writes_a_row_twice(scenario, tmp_path, native):
    rng = random.Random(2023)
    texts = []
    for trial in range(12):
        csv = tmp_path / f"run{trial}.csv"
        assert _run(scenario, csv, native, after=rng.uniform(0.05, 0.4)), "the run ignored Ctrl-C"
        texts.append(csv.read_text().splitlines())
    last = max(float(lines[-1].split(",")[0]) for lines in texts if len(lines) > 1)
    clean = tmp_path / "clean.csv"
    assert not _run(scenario, clean, native, stop=round(last + 0.01, 3))
    expected = clean.read_text().splitlines()
    for lines in texts:
        assert lines == expected[:len(lines)]


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")    # ctypes prints the escape
def test_a_callback_that_does_not_finish_stops_the_kernel(scenario, tmp_path, monkeypatch):
    """An exception that escapes the kernel's Python callback (ctypes prints it and returns an undefined value) is
    never taken for success: the callback did not set its `finished` flag, the kernel stops at that step and the
    run raises, the rows before it a clean run's."""
    from cosim.master.native import callbacks

    calls, finish = [0], callbacks.PythonBlocks._call

    def escapes(self, k, which):
        calls[0] += 1
        if calls[0] == 2001:
            raise KeyboardInterrupt         # outside _call's try: what a signal there used to do
        return finish(self, k, which)

    monkeypatch.setattr(callbacks.PythonBlocks, "_call", escapes)
    csv = tmp_path / "stopped.csv"
    assert _run(scenario, csv, native=True, stop=10.0), "the run went on"
    monkeypatch.undo()
    lines = csv.read_text().splitlines()
    clean = tmp_path / "clean.csv"
    assert not _run(scenario, clean, native=True, stop=10.0)
    assert 1 < len(lines) < 10002 and lines == clean.read_text().splitlines()[:len(lines)]
