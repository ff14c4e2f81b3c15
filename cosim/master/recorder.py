"""The recorder: the observer that stores the recorded signals and streams them to CSV."""
from __future__ import annotations

import numbers
import os
from array import array
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from cosim.core import interrupts
from cosim.core.codegen import compile_function
from cosim.core.errors import ConfigError, OutputError
from cosim.core.variables import TYPES
from cosim.master.observers import Observer

_ACCEPTED = {"integer": numbers.Integral, "enumeration": numbers.Integral,
             "boolean": (bool, numbers.Integral, np.bool_), "string": str, "binary": bytes}


MAX_PRECISION = 17    # significant digits that write every float64 exactly; more only adds noise digits


def check_precision(precision: object, where: str = "precision") -> int:
    """The number of significant digits of recorded floats: a whole number from 1 to MAX_PRECISION."""
    if not isinstance(precision, int) or isinstance(precision, bool) or not 1 <= precision <= MAX_PRECISION:
        raise ConfigError(f"{where} must be a whole number of significant digits from 1 to {MAX_PRECISION} "
                          f"({MAX_PRECISION} writes every float exactly), not {precision!r}")
    return precision


def _csv_text(value: str) -> str:
    """A String value or a column name as one CSV field (RFC 4180): quoted, quotes doubled, when it holds a comma,
    quote or line break (or leading or trailing blanks, which readers may strip)."""
    if any(ch in value for ch in ',"\r\n') or value != value.strip():
        return '"' + value.replace('"', '""') + '"'
    return value


def csv_header(columns: Sequence[str]) -> str:
    """The CSV header line of `columns`, each field quoted as a value would be."""
    return ",".join(map(_csv_text, columns)) + "\n"


class Recorder(Observer):
    """Stores chosen signals into preallocated chunks and streams each full chunk to CSV.

    Rows are written and flushed chunk by chunk, so when a run fails every row computed before the
    failing step is on disk. Each chunk is formatted first, taken out of the buffer, then written in one unbuffered
    write with signals held, so an interrupt never writes a row twice; a write that fails (disk full, file size
    limit) is an OutputError naming the file, and the file is cut after its last complete row. ``every`` records
    every k-th base step (the start time is always kept).

    Every type is recorded as what it is: floats with ``precision`` significant digits (Float32 with
    the shortest text that reads back as the same Float32), integers and Enumerations as whole numbers,
    Booleans as 0 and 1, String as text (CSV-quoted when needed), Binary as hex. The DataFrame has one
    dtype per column (float64, float32, int8 ... uint64, bool, object for String and Binary).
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
        self.fmt = f"%.{precision}g"
        self._chunks: list[tuple[np.ndarray, list]] = []
        self._file: BinaryIO | None = None
        self._size = 0            # bytes of the CSV that hold complete rows
        self.rows_written = 0
        self.after_step: Callable[[int], None] = lambda k: None
        # record_at(t): the current values as one row at time t, whatever `every` says (the last row of a
        # run that a component ended early)
        self.record_at: Callable[[float], None] = lambda t: None
        self._types: list[str] = ["Float64"] * len(self.columns)
        # a faster writer of the float-only chunk as CSV text, the same as np.savetxt with `fmt` (the native kernel's)
        self.format_floats: Callable[[np.ndarray], str] | None = None

    def start(self, execution: Any) -> None:
        alg = execution.algorithm
        exp = execution.experiment
        system = execution.system
        self._types = ["Float64"] + [system.component(c).variable(v).type for c, v in self.signals]
        # float columns (time first) go to one flat array of doubles, every other column to a list
        self._float_cols = [j for j, t in enumerate(self._types) if TYPES[t].kind == "float"]
        self._other_cols = [j for j, t in enumerate(self._types) if TYPES[t].kind != "float"]
        nf, no = len(self._float_cols), len(self._other_cols)
        self._nf, self._no = nf, no
        self._buffer = array("d", bytes(8 * nf * self.chunk_rows))
        self._objects: list = [None] * (no * self.chunk_rows)
        self._pos = [0]
        if self.csv is not None:
            with interrupts.held:      # a CSV that exists has its header
                try:
                    self.csv.parent.mkdir(parents=True, exist_ok=True)
                    self._file = open(self.csv, "wb", buffering=0)
                except OSError as exc:
                    raise ConfigError(f"cannot write the CSV {str(self.csv)!r}: {exc.strerror or exc}; give another "
                                      "output file (-o, [output] csv)") from None
                self._write(csv_header(self.columns), 0)
        env: dict[str, Any] = {"a": self._buffer, "l": self._objects, "pos": self._pos, "t0": float(exp.start),
                               "h": float(exp.step), "N": self.chunk_rows, "flush": self._flush_chunk,
                               "wrong": self._wrong}
        place = {j: ("a", "o", q) for q, j in enumerate(self._float_cols)}
        place.update({j: ("l", "p", q) for q, j in enumerate(self._other_cols)})
        lines = []
        for j, (c, v) in enumerate(self.signals, start=1):
            target, offset, q = place[j]
            slot = alg.slots.get((c, v))
            if slot is not None and target == "l" and isinstance(slot[0], list):
                # a Python component's list holds whatever it was given: check the kind as it is recorded
                key = f"b{j}"
                env[key], env[f"ok{j}"] = slot[0], _ACCEPTED[TYPES[self._types[j]].kind]
                lines += [f"v = {key}[{slot[1]}]", f"if not isinstance(v, ok{j}):", f"    wrong({j}, v)",
                          f"l[p + {q}] = v"]
            elif slot is not None:
                key = f"b{j}"
                env[key] = slot[0]
                lines.append(f"{target}[{offset} + {q}] = {key}[{slot[1]}]")
            else:
                key = f"g{j}"
                comp = system.component(c)
                env[key] = (lambda comp=comp, v=v: comp.get([v])[0])
                lines.append(f"{target}[{offset} + {q}] = {key}()")
        guard = [f"if (k + 1) % {self.every}:", "    return"] if self.every > 1 else []
        body = guard + ["i = pos[0]", f"o = i * {nf}", *([f"p = i * {no}"] if no else []),
                        "a[o] = t0 + (k + 1) * h", *lines, "i += 1", "pos[0] = i", "if i == N:", "    flush()"]
        self.after_step = compile_function("after_step", ["k"], body, env, "<cosim-recorder>")
        self.record_at = compile_function("record_at", ["t"],
                                          ["i = pos[0]", f"o = i * {nf}", *([f"p = i * {no}"] if no else []),
                                           "a[o] = t", *lines, "i += 1", "pos[0] = i", "if i == N:", "    flush()"],
                                          env, "<cosim-recorder-at>")
        self.after_step(-1)   # the start time

    def _wrong(self, j: int, value: Any) -> None:
        from cosim.core.errors import ComponentError

        c, v = self.signals[j - 1]
        raise ComponentError(f"cannot record {c}.{v} ({self._types[j]}): the value {value!r} is not of that type",
                             component=c)

    def _flush_chunk(self) -> None:
        with interrupts.held:
            rows = self._pos[0]
            if rows == 0:
                return
            block = np.frombuffer(self._buffer, dtype=np.float64, count=rows * self._nf).reshape(rows, self._nf)
            objects = self._objects[:rows * self._no]
            text = self._text(block, objects, rows) if self._file is not None else None
            self._pos[0] = 0
            if self.keep:
                self._chunks.append((block.copy(), objects))
            if text is None:
                self.rows_written += rows
            else:
                self._write(text, rows)

    def _text(self, block: np.ndarray, objects: list, rows: int) -> str:
        if self._no:
            return self._csv_rows(block, objects, rows)
        if self.format_floats is not None:
            return self.format_floats(block)
        line = ",".join([self.fmt] * self._nf) + "\n"      # what np.savetxt(fmt=fmt, delimiter=",") writes
        return "".join([line % tuple(row) for row in block.tolist()])

    def _write(self, text: str, rows: int) -> None:
        """`text` (`rows` rows) at the end of the CSV; on a failed write the file ends at its last complete row."""
        data, done = text.encode("utf-8"), 0
        try:
            while done < len(data):
                done += self._file.write(memoryview(data)[done:]) or 0
        except OSError as exc:
            kept = data.rfind(b"\n", 0, done) + 1
            self.rows_written += data.count(b"\n", 0, kept) if rows else 0
            file, self._file = self._file, None
            try:
                os.ftruncate(file.fileno(), self._size + kept)
            except OSError:
                pass                    # /dev/full, a pipe: nothing to cut
            file.close()
            reason = os.strerror(exc.errno).lower() if exc.errno else str(exc)
            raise OutputError(f"{reason} writing {self.csv}: it ends after its last complete row "
                              f"({self.rows_written} rows)", path=self.csv) from None
        self._size += len(data)
        self.rows_written += rows
    def _csv_rows(self, block: np.ndarray, objects: list, rows: int) -> str:
        columns: list[list[str] | None] = [None] * len(self.columns)
        for q, j in enumerate(self._float_cols):
            values = block[:, q].tolist()
            if self._types[j] == "Float32" and self.precision >= 9:
                columns[j] = [str(np.float32(x)) for x in values]
            else:
                fmt = self.fmt
                columns[j] = [fmt % x for x in values]
        no = self._no
        for q, j in enumerate(self._other_cols):
            values = objects[q::no]
            kind = TYPES[self._types[j]].kind
            if kind == "string":
                columns[j] = [_csv_text(x) for x in values]
            elif kind == "binary":
                columns[j] = [(x or b"").hex() for x in values]     # fmpy gives None for a null pointer
            elif kind == "boolean":     # an FMI 2.0 Boolean is any C int: nonzero is true
                columns[j] = ["1" if x else "0" for x in values]
            else:
                columns[j] = [str(int(x)) for x in values]
        return "".join(",".join(row) + "\n" for row in zip(*columns))

    def finish(self) -> None:
        try:
            if hasattr(self, "_pos"):
                self._flush_chunk()
        finally:
            if self._file is not None:
                self._file.close()
                self._file = None

    def observe(self, k: int) -> None:
        """The old name of after_step."""
        self.after_step(k)

    def flush(self) -> None:
        """Hand the rows recorded so far on (to the CSV file and to dataframe()) without waiting for a full chunk."""
        if hasattr(self, "_pos"):
            self._flush_chunk()

    def dataframe(self):
        """Everything recorded so far as a pandas DataFrame (needs keep=True), one dtype per column."""
        import pandas as pd

        if not getattr(self, "_no", 0):
            data = np.vstack([b for b, _ in self._chunks]) if self._chunks else np.empty((0, len(self.columns)))
            return pd.DataFrame(data, columns=self.columns)
        floats = np.vstack([b for b, _ in self._chunks]) if self._chunks else np.empty((0, self._nf))
        objects = [x for _, o in self._chunks for x in o]
        data: dict[str, Any] = {}
        for q, j in enumerate(self._float_cols):
            data[self.columns[j]] = floats[:, q].astype(TYPES[self._types[j]].dtype)
        for q, j in enumerate(self._other_cols):
            values = objects[q::self._no]
            dtype = TYPES[self._types[j]].dtype
            data[self.columns[j]] = np.array(values, dtype=object) if dtype == "object" else \
                np.array([int(x) for x in values], dtype=dtype)
        return pd.DataFrame({c: data[c] for c in self.columns})
