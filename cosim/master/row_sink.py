"""The row sink: one preallocated chunk of recorded rows, handed on (to the CSV file, to the rows kept for a
DataFrame) each time it is full. The recorder's generated code fills it in Python, the native kernel in C; both
see only this class's public members."""
from __future__ import annotations

import os
from array import array
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from cosim.core import interrupts
from cosim.core.errors import ConfigError, OutputError
from cosim.core.variables import TYPES
from cosim.master.csv_format import csv_header, float_rows, typed_rows


class RowSink:
    """`rows` rows of the columns `columns` (time first) of types `types`, written by whoever records.

    Row i's float columns (time first, in the order of `float_columns`) are `floats[i * nf : (i + 1) * nf]`, its
    other columns (`other_columns`) `objects[i * no : (i + 1) * no]`. A writer fills row `position[0]`, advances
    `position[0]` and calls flush() when it reaches `rows`; flush() also hands on a part-filled chunk. Each chunk is
    formatted first, taken out of the buffer, then written in one unbuffered write with signals held, so an
    interrupt never writes a row twice; a write that fails (disk full, file size limit) is an OutputError naming
    the file, and the file is cut after its last complete row."""

    def __init__(self, columns: Sequence[str], types: Sequence[str], rows: int, csv: Path | None, keep: bool,
                 precision: int) -> None:
        self.columns = list(columns)
        self.types = list(types)
        self.float_columns = [j for j, t in enumerate(self.types) if TYPES[t].kind == "float"]
        self.other_columns = [j for j, t in enumerate(self.types) if TYPES[t].kind != "float"]
        self.nf, self.no = len(self.float_columns), len(self.other_columns)
        self.rows = rows
        self.precision = precision
        self.floats = array("d", bytes(8 * self.nf * rows))
        self.objects: list = [None] * (self.no * rows)
        self.position = [0]          # the next row to fill, in a list the generated code and the kernel share
        self.rows_written = 0
        self.csv = csv
        self.keep = keep
        self.chunks: list[tuple[np.ndarray, list]] = []
        self._format_floats: Callable[[np.ndarray], str] = lambda block: float_rows(block, precision)
        self._format_rows: Callable[[np.ndarray, list], str | bytes] | None = None
        self._file: BinaryIO | None = None
        self._size = 0            # bytes of the CSV that hold complete rows

    def use_float_formatter(self, format_floats: Callable[[np.ndarray], str]) -> None:
        """Write float-only chunks with `format_floats` (a faster writer of the same text as float_rows)."""
        if not self.no:
            self._format_floats = format_floats

    def use_formatter(self, format_rows: Callable[[np.ndarray, list], str | bytes]) -> None:
        """Write every chunk with format_rows(block, objects) (a writer of the same text as typed_rows that knows where
        the rows came from, as text or its UTF-8 bytes); it is called on each flush of a CSV (a sink without a CSV
        formats nothing)."""
        self._format_rows = format_rows

    def open(self) -> None:
        """Create the CSV (if any) with its header: a CSV that exists has its header."""
        if self.csv is None:
            return
        with interrupts.held:
            try:
                self.csv.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.csv, "wb", buffering=0)
            except OSError as exc:
                raise ConfigError(f"cannot write the CSV {str(self.csv)!r}: {exc.strerror or exc}; give another "
                                  "output file (-o, [output] csv)") from None
            self._write(csv_header(self.columns), 0)

    def flush(self) -> None:
        """Hand the rows filled so far on and start the chunk again."""
        with interrupts.held:
            rows = self.position[0]
            if rows == 0:
                return
            block = np.frombuffer(self.floats, dtype=np.float64, count=rows * self.nf).reshape(rows, self.nf)
            # the rows' other columns: a copy only where they are kept (a formatter reads the chunk's rows alone)
            objects = self.objects[:rows * self.no] if self.keep or self._format_rows is None else self.objects
            text = None
            if self._file is not None and self._format_rows is not None:
                text = self._format_rows(block, objects)
            elif self._file is not None:
                text = typed_rows(block, objects, self.types, self.float_columns, self.other_columns,
                                  self.precision) if self.no else self._format_floats(block)
            self.position[0] = 0
            if self.keep:
                self.chunks.append((block.copy(), objects))
            if text is None:
                self.rows_written += rows
            else:
                self._write(text, rows)

    def close(self) -> None:
        """Hand the last rows on and close the CSV."""
        try:
            self.flush()
        finally:
            if self._file is not None:
                self._file.close()
                self._file = None

    def _write(self, text: str | bytes, rows: int) -> None:
        """`text` (`rows` rows) at the end of the CSV; on a failed write the file ends at its last complete row."""
        data, done = text.encode("utf-8") if isinstance(text, str) else text, 0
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

    def dataframe(self):
        """The rows handed on so far (keep=True) as a pandas DataFrame, one dtype per column."""
        import pandas as pd

        if not self.no:
            data = np.vstack([b for b, _ in self.chunks]) if self.chunks else np.empty((0, len(self.columns)))
            return pd.DataFrame(data, columns=self.columns)
        floats = np.vstack([b for b, _ in self.chunks]) if self.chunks else np.empty((0, self.nf))
        objects = [x for _, o in self.chunks for x in o]
        out: dict[str, Any] = {}
        for q, j in enumerate(self.float_columns):
            out[self.columns[j]] = floats[:, q].astype(TYPES[self.types[j]].dtype)
        for q, j in enumerate(self.other_columns):
            values = objects[q::self.no]
            dtype = TYPES[self.types[j]].dtype
            out[self.columns[j]] = np.array(values, dtype=object) if dtype == "object" else \
                np.array([int(x) for x in values], dtype=dtype)
        return pd.DataFrame({c: out[c] for c in self.columns})
