"""FMI 3.0 early return through the native kernel's own flag path (kernel.c OP_STEP3 -> R_FLAG -> runner._stopped).

tests/fmus_raw/early_decay (x' = -x, stepped exactly, scalar variables only, so the kernel drives it in C) stops a
step early at t_end (earlyReturn and terminateSimulation: the run ends normally at lastSuccessfulTime) or at
t_early (earlyReturn alone, which breaks the standard: the importer instantiates with earlyReturnAllowed = false).
Each case runs with `[experiment] native = true` and `native = false` and must give the same exit code, stdout
notes, stderr and CSV bytes; the reference for the values is exp(-t). Every native run must say "m in C", so a
silent fall-back to the Python step fails the test.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from cosim.master.observers import Observer
from raw_fmus import RAW, build_raw_fmu

EARLY = ("component 'm': fmi3DoStep returned early (earlyReturn = true, lastSuccessfulTime = 0.25 s) although the "
         "importer did not allow early return (earlyReturnAllowed = false)")


@pytest.fixture(scope="module")
def decay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """early_decay.fmu, which passes fmpy's validation (every run here loads it validated, as `cosim run` does)."""
    from fmpy.validation import validate_fmu

    fmu = build_raw_fmu(RAW / "early_decay", tmp_path_factory.mktemp("early_decay"))
    assert validate_fmu(str(fmu)) == []
    return fmu


class Run(NamedTuple):
    code: int
    out: str
    err: str           # the CSV's path replaced by <csv>, without the native-stepping note
    csv: bytes
    note: str          # the native-stepping note (in the summary, or on stderr after a failure)


def _native_note(notes: list[str]) -> str:
    return next((n for n in notes if n.startswith("native stepping")), "")


def _notes(out: str, err: str) -> list[str]:
    """The notes `cosim run` printed: in its summary, or on stderr after a failure."""
    return [line[len("  note: "):] for line in out.splitlines() if line.startswith("  note: ")] + \
        [line[len("note: "):] for line in err.splitlines() if line.startswith("note: ")]


def _run(tmp_path: Path, capsys: pytest.CaptureFixture, decay: Path, parameters: str, native: bool) -> Run:
    """`cosim run` of m = early_decay (stop 1 s, step 0.1 s) with `parameters`."""
    folder = tmp_path / ("native" if native else "python")
    folder.mkdir()
    path = folder / "s.toml"
    path.write_text(f"[experiment]\nstart = 0.0\nstop = 1.0\nstep = 0.1\nnative = {str(native).lower()}\n"
                    f'[components.m]\nfmu = "{decay}"\nparameters = {{ {parameters} }}\n')
    csv = folder / "out.csv"
    code = main(["run", str(path), "-o", str(csv), "--quiet"])
    out, err = capsys.readouterr()
    note = _native_note(_notes(out, err))
    err = "".join(line for line in err.replace(str(csv), "<csv>").splitlines(keepends=True)
                  if not line.startswith("note: native stepping"))
    return Run(code, out, err, csv.read_bytes(), note)


def _both(tmp_path, capsys, decay, parameters: str) -> Run:
    """The native and the Python-step run: the kernel drove m in C, and both wrote the same bytes and messages."""
    native, python = (_run(tmp_path, capsys, decay, parameters, flag) for flag in (True, False))
    assert native.note == "native stepping: m in C", native.note
    assert python.note == ""
    assert native.code == python.code
    assert native.csv == python.csv
    assert native.err == python.err
    assert [n for n in _notes(native.out, "") if not n.startswith("native stepping")] == _notes(python.out, "")
    return native


def test_terminate_inside_a_step_ends_at_last_successful_time(tmp_path, capsys, decay):
    """t_end = 0.25 s inside the step 0.2 -> 0.3: the last row is at 0.25 s with the FMU's x there."""
    run = _both(tmp_path, capsys, decay, "t_end = 0.25")
    assert run.code == 0 and run.err == ""
    assert "note: native stepping: m in C" in run.out
    assert "component 'm' asked to end the simulation; the run ended normally at t = 0.25 s (step 3 of 10)" in run.out
    df = pd.read_csv(tmp_path / "native" / "out.csv")
    np.testing.assert_allclose(df["time"], [0.0, 0.1, 0.2, 0.25], rtol=0, atol=1e-15)
    np.testing.assert_allclose(df["m.x"], np.exp(-df["time"]), rtol=1e-11)


def test_early_return_without_terminate_fails_after_writing_the_rows_before(tmp_path, capsys, decay):
    """t_early = 0.25 s: exit code 1, the error naming m, lastSuccessfulTime and the failing step; rows to 0.2 s."""
    run = _both(tmp_path, capsys, decay, "t_early = 0.25")
    assert run.code == 1
    error = next(line for line in run.err.splitlines() if line.startswith("error: "))
    assert error.startswith(f"error: {EARLY}; FMU log: ") and error.endswith(" at t = 0.2 s (step 2 of 10)"), error
    assert "3 rows computed before the failure are in <csv>" in run.err
    df = pd.read_csv(tmp_path / "native" / "out.csv")
    np.testing.assert_allclose(df["time"], [0.0, 0.1, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(df["m.x"], np.exp(-df["time"]), rtol=1e-11)


# in a system: another FMU after it, both algorithms, multi-rate, chunk boundaries, every k-th row, observers ------
class Steps(Observer):
    """The steps after which it was called."""

    def __init__(self) -> None:
        self.steps: list[int] = []

    def after_step(self, k: int) -> None:
        self.steps.append(k)


def _compare(make: Callable[[], System], tmp_path: Path, algorithm: str = "gauss-seidel",
             **options: Any) -> tuple[list[str], str, list[int], Execution]:
    """make()'s system run in the kernel and on the Python step (Execution `options`): every component in C, the
    same CSV bytes, error, notes, end and observed steps. The native run's CSV lines, error ("" if none), the steps
    an observer saw, the execution."""
    runs = []
    for native in (True, False):
        csv = tmp_path / f"{'native' if native else 'python'}.csv"
        observer = Steps()
        execution = Execution(make(), Experiment(start=0.0, stop=1.0, step=0.1, algorithm=algorithm, native=native),
                              csv=csv, keep=False, observers=[observer], **options)
        error = ""
        try:
            execution.execute()
        except ComponentError as exc:
            error = str(exc)
        runs.append((csv.read_bytes(), error, execution.result.notes, execution.result.terminated, observer.steps))
        if native:
            names = ", ".join(c.name for c in execution.system.components)
            assert _native_note(execution.result.notes) == f"native stepping: {names} in C", execution.result.notes
            native_run = execution
    (data, error, notes, terminated, steps), python = runs
    assert (data, error, terminated, steps) == (python[0], python[1], python[3], python[4])
    assert [n for n in notes if not n.startswith("native stepping")] == python[2]
    return data.decode().splitlines(), error, steps, native_run


CASES = [(algorithm, multiplier, rows) for algorithm in ("gauss-seidel", "jacobi") for multiplier in (1, 2)
         for rows in (1, 2, 3)]


@pytest.mark.parametrize("algorithm, multiplier, rows", CASES, ids=[f"{a}-x{m}-rows{r}" for a, m, r in CASES])
@pytest.mark.parametrize("flag", ["t_end", "t_early"])
def test_in_a_system_the_kernel_ends_or_fails_as_the_python_step(tmp_path, build_test_fmu, decay, flag, algorithm,
                                                                 multiplier, rows):
    """m stops at 0.25 s (in its step from 0.2 s, also when it steps 0.2 s at a time); the lag stepped after it
    completes the base step; chunks of 1-3 rows put a flush right before the stopping step or not."""
    lag = build_test_fmu("first_order_lag", "2.0")

    def make() -> System:
        system = System()
        system.add(FMUComponent("m", decay, parameters={flag: 0.25}), step_multiplier=multiplier)
        system.add(FMUComponent("lag", lag, parameters={"T": 0.05}))
        system.connect("m.x", "lag.u", gain=2.0)
        return system
    lines, error, _, execution = _compare(make, tmp_path, algorithm, chunk_rows=rows)
    header, last = lines[0].split(","), lines[-1].split(",")
    if flag == "t_end":
        assert error == "" and execution.result.terminated == ("m", pytest.approx(0.25))
        assert len(lines) == 5 and float(last[0]) == 0.25
        assert math.isclose(float(last[header.index("m.x")]), math.exp(-0.25), rel_tol=1e-11)
    else:
        assert error.startswith(EARLY) and error.endswith(" at t = 0.2 s (step 2 of 10)"), error
        assert len(lines) == 4 and float(last[0]) == 0.2


def _decays(decay: Path, **parameters: dict[str, float]) -> System:
    """One early_decay per keyword, with those parameters, not connected."""
    system = System()
    for name, values in parameters.items():
        system.add(FMUComponent(name, decay, parameters=values))
    return system


@pytest.mark.parametrize("flag", ["t_end", "t_early"])
def test_every_third_row_and_an_observer_of_every_step(tmp_path, decay, flag):
    """With an observer of every step the kernel runs one step per call: the end at 0.55 s keeps its row (every = 3
    would skip it) and the observer sees step 5; an early return fails there, the observer saw steps 0-4."""
    lines, error, steps, _ = _compare(lambda: _decays(decay, m={flag: 0.55}), tmp_path, every=3)
    if flag == "t_end":
        assert error == "" and [line.split(",")[0] for line in lines[1:]] == ["0", "0.3", "0.55"]
        assert steps == [0, 1, 2, 3, 4, 5]
    else:
        assert error.startswith(EARLY.replace("0.25 s", "0.55 s")) and error.endswith(" at t = 0.5 s (step 5 of 10)")
        assert [line.split(",")[0] for line in lines[1:]] == ["0", "0.3"] and steps == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("a, b, outcome", [
    ("t_end", "t_early", "b fails"), ("t_early", "t_end", "a fails"), ("t_end", "t_end", "both end")])
def test_two_fmus_stopping_in_the_same_step(tmp_path, decay, algorithm, a, b, outcome):
    """After the first stop in a step the kernel goes on from the next operation and meets the second: an end then
    a failure fails, a failure fails at once, two ends at the same time end the run once, at that time."""
    lines, error, steps, execution = _compare(lambda: _decays(decay, a={a: 0.25}, b={b: 0.25}), tmp_path, algorithm)
    if outcome == "both end":
        assert error == "" and execution.result.terminated == ("a", pytest.approx(0.25))
        assert "components 'a', 'b' asked to end the simulation; the run ended normally at t = 0.25 s" in \
            " ".join(execution.result.notes)
        assert lines[-1].split(",")[0] == "0.25" and steps == [0, 1, 2]
    else:
        name = outcome[0]
        assert error.startswith(EARLY.replace("'m'", repr(name))), error
        assert len(lines) == 4 and steps == [0, 1]


@pytest.mark.parametrize("order", ["ab", "ba"])
def test_two_fmus_ending_at_different_times_in_one_step_end_at_the_earlier(tmp_path, decay, order):
    """a stops at 0.25 s, b at 0.22 s, in the same step: the run ends at 0.22 s, whichever of them steps first (the
    last row's time does not depend on the order of the components), in the kernel as on the Python step."""
    stops = {"a": {"t_end": 0.25}, "b": {"t_end": 0.22}}
    lines, error, _, execution = _compare(lambda: _decays(decay, **{n: stops[n] for n in order}), tmp_path)
    assert error == "" and execution.result.terminated == ("b", pytest.approx(0.22))
    header, last = lines[0].split(","), lines[-1].split(",")
    assert float(last[0]) == 0.22
    assert math.isclose(float(last[header.index("b.x")]), math.exp(-0.22), rel_tol=1e-11)
