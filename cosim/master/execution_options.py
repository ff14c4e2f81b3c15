"""The options of an Execution: how a run runs and records, as one immutable object."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class ExecutionOptions:
    """How an Execution runs and records (immutable; dataclasses.replace makes a changed copy).

    Parameters
    ----------
    record: the signals to record ("component.variable" or shell patterns); None records every output.
    csv: the CSV file the rows stream to; None writes none.
    every: record every k-th base step (the start time is always kept).
    progress: show a progress bar (tqdm).
    keep: keep the rows for a DataFrame (run(), Recorder.dataframe()); False keeps only the CSV.
    precision: significant digits of recorded floats, 1 to 17.
    chunk_rows: rows a chunk of the recorder holds; each full chunk is written to the CSV.
    reuse: the caller has instantiated the components and keeps them for further runs (cosim.studies.sweep resets
        and reruns them): the execution neither instantiates nor frees them.
    debug: run the interpreted step (step.py) instead of the compiled one or the native kernel; the same results.
    native: run the native kernel where the experiment allows it ([experiment] native) and it can run the system;
        False: the compiled Python step.
    timeout: wall-clock limit of execute(), s (RunTimeout past it); None: no limit.
    timeout_since: the perf_counter() time the limit counts from (None: from initialize()).
    event_rows: [output] events: a row just before and one just after each FMI 3.0 event in event mode, and each
        event of a model-exchange component (cosim.master.event_rows).
    notes: notes for the run's summary from what made the execution (a scenario's loading notes), first.
    context: a context entered before the components are instantiated and left after they are freed (the FMI call
        log of [output] fmi_log: Scenario.execution gives cosim.fmi.call_log.recording); None: none.
    """

    record: Sequence[str] | None = None
    csv: str | Path | None = None
    every: int = 1
    progress: bool = False
    keep: bool = True
    precision: int = 12
    chunk_rows: int = 1000
    reuse: bool = False
    debug: bool = False
    native: bool = True
    timeout: float | None = None
    timeout_since: float | None = None
    event_rows: bool = False
    notes: tuple[str, ...] = ()
    context: Callable[[], AbstractContextManager[Any]] | None = None


_DEFAULTS = ExecutionOptions()


def options_from(options: ExecutionOptions | None, **keywords: Any) -> ExecutionOptions:
    """`options`, or (None) the options the keywords of earlier Execution versions give; a keyword that differs
    from its default next to `options` is a TypeError (one of the two would be lost)."""
    if options is None:
        return ExecutionOptions(**keywords)
    changed = [k for k, v in keywords.items() if v != getattr(_DEFAULTS, k)]
    if changed:
        raise TypeError(f"Execution: give either options= or the keywords {', '.join(changed)}, not both")
    return options


RECORDING = ("record", "csv", "every", "keep", "precision", "chunk_rows", "event_rows")   # fixed once the recorder is made
