"""The recorder: the observer that reads the recorded signals after every step into a row sink (row_sink.py),
which streams them to CSV (csv_format.py) and keeps them for a DataFrame."""
from __future__ import annotations

import numbers
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Callable

import numpy as np

from cosim.core.codegen import compile_function
from cosim.core.errors import ComponentError
from cosim.core.variables import TYPES
from cosim.master.csv_format import check_precision
from cosim.master.observers import Observer, RunView
from cosim.master.row_sink import RowSink

_ACCEPTED = {"integer": numbers.Integral, "enumeration": numbers.Integral,
             "boolean": (bool, numbers.Integral, np.bool_), "string": str, "binary": bytes}


class Recorder(Observer):
    """Reads chosen signals after every step into a row sink (RowSink), which streams each full chunk to CSV.

    Rows are written and flushed chunk by chunk, so when a run fails every row computed before the failing step is
    on disk (RowSink says how a failed write ends the file). ``every`` records every k-th base step (the start time
    is always kept).

    Every type is recorded as what it is (csv_format.py): floats with ``precision`` significant digits (Float32 with
    the shortest text that reads back as the same Float32), integers and Enumerations as whole numbers, Booleans as
    0 and 1, String as text (CSV-quoted when needed), Binary as hex. The DataFrame has one dtype per column
    (float64, float32, int8 ... uint64, bool, object for String and Binary).
    """

    def __init__(self, signals: Sequence[tuple[str, str]], csv: str | Path | None = None, every: int = 1,
                 chunk_rows: int = 1000, keep: bool = True, precision: int = 12) -> None:
        if not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be a whole number >= 1, not {every!r}")
        self.signals = list(signals)
        self.columns = ["time"] + [f"{c}.{v}" for c, v in self.signals]
        self.csv = Path(csv) if csv is not None else None
        self.every = every
        self.chunk_rows = chunk_rows
        self.keep = keep
        self.precision = check_precision(precision)
        self.sink: RowSink | None = None     # made by start(): the rows, for the native kernel to write too
        self._env: dict[str, Any] = {}      # start(): the recorder's generated code's names, and its lines by column
        self._lines: dict[int, list[str]] = {}
        self.after_step: Callable[[int], None] = lambda k: None
        # record_at(t): the current values as one row at time t, whatever `every` says (the last row of a
        # run that a component ended early, the rows of the variable-step loop)
        self.record_at: Callable[[float], None] = lambda t: None
        self.values_into: Callable[[list], None] = lambda out: None     # start(): the current values into `out`

    @property
    def rows_written(self) -> int:
        return self.sink.rows_written if self.sink is not None else 0

    def start(self, view: RunView) -> None:
        exp = view.experiment
        types = ["Float64"] + [view.variable(s).type for s in self.signals]
        self.sink = sink = RowSink(self.columns, types, self.chunk_rows, self.csv, self.keep, self.precision)
        sink.open()
        nf, no = sink.nf, sink.no
        env: dict[str, Any] = {"a": sink.floats, "l": sink.objects, "pos": sink.position, "t0": float(exp.start),
                               "h": float(exp.step), "N": self.chunk_rows, "flush": sink.flush,
                               "wrong": self._wrong}
        place = {j: ("a", "o", q) for q, j in enumerate(sink.float_columns)}
        place.update({j: ("l", "p", q) for q, j in enumerate(sink.other_columns)})
        self._env, self._lines = env, {}
        sources = []
        for j, signal in enumerate(self.signals, start=1):
            target, offset, q = place[j]
            slot = view.slot(signal)
            key = f"b{j}"
            sources.append(f"{key}[{slot[1]}]" if slot is not None else f"{key}()")
            if slot is not None and target == "l" and isinstance(slot[0], list):
                # a Python component's list holds whatever it was given: check the kind as it is recorded
                env[key], env[f"ok{j}"] = slot[0], _ACCEPTED[TYPES[types[j]].kind]
                self._lines[j] = [f"v = {key}[{slot[1]}]", f"if not isinstance(v, ok{j}):", f"    wrong({j}, v)",
                                  f"l[p + {q}] = v"]
            elif slot is not None:
                env[key] = slot[0]
                self._lines[j] = [f"{target}[{offset} + {q}] = {key}[{slot[1]}]"]
            else:
                env[key] = (lambda signal=signal: view.get(signal))
                self._lines[j] = [f"{target}[{offset} + {q}] = {key}()"]
        self.values_into = compile_function("values_into", ["out"], [f"out[{j}] = {src}" for j, src in
                                                                     enumerate(sources)] or ["pass"],
                                            env, "<cosim-recorder-values>")
        lines = [ln for j in self._lines for ln in self._lines[j]]
        guard = [f"if (k + 1) % {self.every}:", "    return"] if self.every > 1 else []
        body = guard + ["i = pos[0]", f"o = i * {nf}", *([f"p = i * {no}"] if no else []),
                        "a[o] = t0 + (k + 1) * h", *lines, "i += 1", "pos[0] = i", "if i == N:", "    flush()"]
        self.after_step = compile_function("after_step", ["k"], body, env, "<cosim-recorder>")
        self.record_at = compile_function("record_at", ["t"],
                                          ["i = pos[0]", f"o = i * {nf}", *([f"p = i * {no}"] if no else []),
                                           "a[o] = t", *lines, "i += 1", "pos[0] = i", "if i == N:", "    flush()"],
                                          env, "<cosim-recorder-at>")
        self.after_step(-1)   # the start time

    def write_row(self, t: float, values: Sequence[Any]) -> None:
        """One row at time t of `values` (one per signal, in signal order), whatever `every` says: the rows at events
        (values_into(out) puts the current values into `out`)."""
        sink = self.sink
        i = sink.position[0]
        o, p = i * sink.nf, i * sink.no
        sink.floats[o] = t
        for q, j in enumerate(sink.float_columns[1:], start=1):
            sink.floats[o + q] = values[j - 1]
        for q, j in enumerate(sink.other_columns):
            sink.objects[p + q] = values[j - 1]
        sink.position[0] = i + 1
        if i + 1 == sink.rows:
            sink.flush()

    def object_writer(self, columns: Sequence[int]) -> Callable[[int], None]:
        """put(i): the values of the non-float columns `columns` (signal indices from 1) into row i of the sink,
        each checked as after_step checks it; for a writer that fills the other columns itself (the native kernel)."""
        lines = [f"p = i * {self.sink.no}", *(ln for j in columns for ln in self._lines[j])]
        return compile_function("put", ["i"], lines, self._env, "<cosim-recorder-put>")

    def _wrong(self, j: int, value: Any) -> None:
        c, v = self.signals[j - 1]
        raise ComponentError(f"cannot record {c}.{v} ({self.sink.types[j]}): the value {value!r} is not of that "
                             "type", component=c)

    def finish(self) -> None:
        if self.sink is not None:
            self.sink.close()

    def observe(self, k: int) -> None:
        """The old name of after_step."""
        self.after_step(k)

    def flush(self) -> None:
        """Hand the rows recorded so far on (to the CSV file and to dataframe()) without waiting for a full chunk."""
        if self.sink is not None:
            self.sink.flush()

    def dataframe(self):
        """Everything recorded so far as a pandas DataFrame (needs keep=True), one dtype per column."""
        if self.sink is None:
            import pandas as pd

            return pd.DataFrame(np.empty((0, len(self.columns))), columns=self.columns)
        return self.sink.dataframe()
