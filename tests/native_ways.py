"""One system run three ways (the native kernel, the compiled and the interpreted Python step) into CSV files, for
the tests that the kernel writes the Python step's bytes and fails as it does."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.master.execution import Execution

WAYS = ("native", "compiled", "interpreted")


def run_way(make: Callable[[], Any], tmp_path: Path, way: str, every: int = 1, record=None, keep: bool = False,
            precision: int = 12, **exp) -> tuple[bytes, list[str], str | None, Execution]:
    """The CSV's bytes, the native-stepping notes, the error (None) and the execution of one way (0.3 s of 0.01 s
    steps unless `exp` says otherwise; chunks of 8 rows, so runs span several)."""
    csv = tmp_path / f"{way}.csv"
    experiment = Experiment(**{"start": 0.0, "stop": 0.3, "step": 0.01, **exp}, native=way == "native")
    execution = Execution(make(), experiment, csv=csv, keep=keep, debug=way == "interpreted", chunk_rows=8,
                          every=every, record=record, precision=precision)
    try:
        execution.execute()
        error = None
    except ComponentError as exc:
        error = str(exc)
    notes = [n for n in execution.result.notes if n.startswith("native stepping")]
    return csv.read_bytes(), notes, error, execution


def all_ways(make: Callable[[], Any], tmp_path: Path, **options) -> tuple[bytes, list[str], str | None, Execution]:
    """The native run, after checking that the three ways wrote the same bytes and ended alike."""
    runs = {way: run_way(make, tmp_path, way, **options) for way in WAYS}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    assert runs["native"][2] == runs["compiled"][2] == runs["interpreted"][2]
    ends = [runs[way][3].result.terminated for way in WAYS]
    assert ends[0] == ends[1] == ends[2]
    return runs["native"]
