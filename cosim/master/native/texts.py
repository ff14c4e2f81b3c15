"""String and Binary values in the native kernel: an FMU's String and Binary reader fetched in C (an OP_TEXT), its
values copied into the kernel (kernel.c's text_t, each with its CSV field), and the recorder's chunks with such
columns written as CSV text in C.

The plan's list of the reader stays what Python reads (a move into a String input, a Python component, the
recorder's last row): TextReader.to_python refreshes it from the kernel's copies that changed, to_c gives the kernel
what Python put there (a value Python fetched itself, a restored checkpoint). A value the kernel cannot take as
Python would (a bad status, a null pointer, a String that is not UTF-8) is fetched by Python at that op, as the
Python step fetches it; a row with a value only Python holds is written by Python (the recorder checks it there).
"""
from __future__ import annotations

import ctypes
import itertools
import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np

from cosim.core.variables import TYPES
from cosim.master.csv_format import typed_rows

V_C = 1     # kernel.c's state of a value the kernel holds (V_PYTHON, 0: one only Python holds)
L_FLOAT, L_INT, L_BOOL, L_TEXT = range(4)
NARGS = {"fmi2GetString": 2, "fmi3GetString": 3, "fmi3GetBinary": 4}   # kernel.c's fetch_text


class Text(ctypes.Structure):
    _fields_ = [("data", ctypes.c_void_p), ("field", ctypes.c_void_p)] + \
               [(n, ctypes.c_int64) for n in ("len", "cap", "flen", "fcap", "version")] + \
               [("state", ctypes.c_int32), ("binary", ctypes.c_int32)]


class TextReader:
    """The kernel's copies of one String or Binary reader's values (`buffer`, the plan's list), and the arguments
    of the OP_TEXT that fetches them (`args`)."""

    def __init__(self, buffer: list, get: Any, lib: ctypes.CDLL) -> None:
        n = len(buffer)
        self.buffer, self.binary, self.lib = buffer, get.name == "fmi3GetBinary", lib
        self.nargs = NARGS[get.name]
        self.values = (Text * n)()
        self.vrs = (ctypes.c_uint32 * n)(*get.vrs)
        self.pointers, self.sizes = (ctypes.c_void_p * n)(), (ctypes.c_size_t * n)()
        self.args = [get.instance, ctypes.addressof(self.vrs), n, ctypes.addressof(self.pointers),
                     ctypes.addressof(self.sizes), ctypes.addressof(self.values)]
        self._seen = [-1] * n        # the version of each value the list holds
        self._given: list[Any] = [object()] * n    # the list's values as last exchanged with the kernel
        weakref.finalize(self, lib.cosim_texts_free, ctypes.addressof(self.values), n)

    def address(self, j: int) -> int:
        return ctypes.addressof(self.values) + j * ctypes.sizeof(Text)

    def to_python(self) -> None:
        """The list from the kernel's values that changed since the last exchange."""
        for j, v in enumerate(self.values):
            if v.version != self._seen[j]:
                self._seen[j] = v.version
                if v.state == V_C:
                    raw = ctypes.string_at(v.data, v.len)
                    self.buffer[j] = raw if self.binary else raw.decode("utf-8")
                self._given[j] = self.buffer[j]

    def to_c(self) -> None:
        """The kernel's values from the list where Python changed it."""
        for j, x in enumerate(self.buffer):
            if x is not self._given[j]:
                data = None
                if isinstance(x, bytes if self.binary else str):
                    try:
                        data = x if self.binary else x.encode("utf-8")
                    except UnicodeEncodeError:    # a lone surrogate: Python records (and fails on) it
                        pass
                self.lib.cosim_text_set(ctypes.byref(self.values[j]), data, len(data or b""), int(self.binary))
                self._seen[j], self._given[j] = self.values[j].version, x


def formats_in_c(types: Sequence[str], precision: int) -> bool:
    """Whether cosim_format_rows writes these columns as typed_rows does (not: Float32 at 9 digits and more, which
    Python writes as the shortest text that reads back as the same Float32)."""
    return not (precision >= 9 and "Float32" in types)


class TextChunks:
    """The CSV text of the recorder's chunks with String or Binary columns: the rows the kernel wrote formatted in
    C (cosim_format_rows), the others (the start row, a row with a value only Python holds, rows the recorder wrote
    after the kernel) by typed_rows; then the chunk's arena and row marks start again. values() gives the rows kept
    for a DataFrame their texts."""

    def __init__(self, kernel: Any, lib: ctypes.CDLL, sink: Any, text_columns: Sequence[int]) -> None:
        self.kernel, self.lib, self.sink = kernel, lib, sink
        layout = []
        floats = {j: q for q, j in enumerate(sink.float_columns)}
        others = {j: q for q, j in enumerate(sink.other_columns)}
        texts = {j: q for q, j in enumerate(text_columns)}
        for j, type_ in enumerate(sink.types):
            kind = TYPES[type_].kind
            if j in floats:
                layout += [L_FLOAT, floats[j]]
            elif j in texts:
                layout += [L_TEXT, texts[j]]
            else:
                layout += [L_BOOL if kind == "boolean" else L_INT, others[j]]
        self.layout = (ctypes.c_int64 * len(layout))(*layout)
        self.rowc = np.zeros(sink.rows, dtype=np.int8)
        self.nt = len(text_columns)
        self.binary = [TYPES[sink.types[j]].kind == "binary" for j in text_columns]
        self.cells = np.zeros(3 * sink.rows * max(1, self.nt), dtype=np.int64)
        self.tlast = np.zeros(2 * max(1, self.nt), dtype=np.int64)
        kernel.nt = self.nt
        kernel.rowc, kernel.cells, kernel.tlast = (a.ctypes.data for a in (self.rowc, self.cells, self.tlast))
        self._out = ctypes.create_string_buffer(64 * len(sink.types) * sink.rows)   # grows to what the rows need
        weakref.finalize(self, lib.cosim_arena_free, ctypes.byref(kernel))
        lib.cosim_chunk_reset(ctypes.byref(kernel))

    def values(self, start: int, end: int) -> list[list[Any]]:
        """The values of each text column in rows start .. end - 1 the kernel wrote, as Python gets them (str or
        bytes): for the rows kept for a DataFrame, one object per distinct value of the chunk."""
        arena = self.kernel.arena
        cells = self.cells[:3 * self.kernel.rows * self.nt].reshape(-1, self.nt, 3)[start:end]
        out = []
        for t, binary in enumerate(self.binary):
            made: dict[tuple[int, int], Any] = {}     # (offset, length): an empty value takes no room
            column = []
            for offset, flen, n in cells[:, t].tolist():
                value = made.get((offset, n))
                if value is None:
                    raw = ctypes.string_at(arena + offset + flen, n) if n else b""
                    value = made[offset, n] = raw if binary else raw.decode("utf-8")
                column.append(value)
            out.append(column)
        return out

    def __call__(self, block: np.ndarray, objects: list) -> bytes:
        sink, rows = self.sink, block.shape[0]
        marks = self.rowc[:rows]
        edges = [0, rows] if marks.all() else [0, *(np.flatnonzero(np.diff(marks)) + 1).tolist(), rows]
        parts = []
        for r0, r1 in itertools.pairwise(edges):
            if marks[r0]:
                parts.append(self._c_rows(r0, r1))
            else:
                no = sink.no
                parts.append(typed_rows(block[r0:r1], objects[r0 * no:r1 * no], sink.types, sink.float_columns,
                                        sink.other_columns, sink.precision).encode("utf-8"))
        self.lib.cosim_chunk_reset(ctypes.byref(self.kernel))
        return b"".join(parts)

    def _c_rows(self, r0: int, r1: int) -> bytes:
        while True:
            out = self._out
            n = self.lib.cosim_format_rows(ctypes.byref(self.kernel), self.layout, len(self.sink.types), r0, r1,
                                           self.sink.precision, out, len(out))
            if n >= 0:
                return ctypes.string_at(out, n)
            self._out = ctypes.create_string_buffer(2 * len(out))
