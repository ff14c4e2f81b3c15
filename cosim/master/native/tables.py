"""The plan's ops as the kernel's table of operations (kernel.c's op_t): one row per op, in the plan's order.

A Move is an OP_MOVE, a LinearMove an OP_LINEAR, a Flush, Step or Fetch of an FMU its fast call (OP_CALL,
OP_STEP2, OP_STEP3), an FMU's String or Binary Fetch an OP_TEXT (texts.py), a Check an OP_CHECK. A component
with a NativeStep is stepped through its C function (OP_NATIVE): its moves go into the step's inputs, its flushes
and the fetches of its outputs have no row (a reader of other variables, such as a model-exchange FMU's Int32
outputs, keeps its fetch). An op that is not a C call on C buffers (a Python component's, an FMU's String set)
goes to Python callbacks (callbacks.py), consecutive ones as one OP_CALLBACK row. What the kernel cannot run at
all (a native step's mismatched arrays, a linear input that is not Float64) makes Operations raise
NativeUnavailable with the component and the reason.
"""
from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from cosim.core.component import FastFunction, H, T
from cosim.master.native.build import NativeUnavailable, load_kernel
from cosim.master.native.texts import TextReader
from cosim.master.plan import Call, Check, ComponentPlan, Fetch, LinearMove, Move, Step, StepPlan

(T_F64, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL) = range(11)
(OP_MOVE, OP_LINEAR, OP_CALL, OP_STEP2, OP_STEP3, OP_CHECK, OP_NATIVE, OP_CALLBACK, OP_TEXT) = range(9)
FLOATS = (T_F64, T_F32)
_CODES = {"d": T_F64, "f": T_F32, "b": T_I8, "B": T_U8, "h": T_I16, "H": T_U16, "?": T_BOOL}
_INTS = {(4, True): T_I32, (4, False): T_U32, (8, True): T_I64, (8, False): T_U64}


class Val(ctypes.Structure):
    _fields_ = [("p", ctypes.c_void_p), ("type", ctypes.c_int64)]


class Row(ctypes.Structure):
    _fields_ = [(n, ctypes.c_int32) for n in ("kind", "comp", "mult", "src_type", "dst_type", "converts", "ahead",
                                              "nargs")] + \
               [(n, ctypes.c_void_p) for n in ("fn", "src", "dst", "prev", "deriv")] + \
               [("a", ctypes.c_uint64 * 6)] + [(n, ctypes.c_double) for n in ("gain", "offset", "inv_h", "H")]


class Kernel(ctypes.Structure):
    _fields_ = [("nops", ctypes.c_int64), ("ops", ctypes.POINTER(Row)), ("t0", ctypes.c_double),
                ("h", ctypes.c_double)] + [(n, ctypes.c_int64) for n in ("every", "nf", "no", "rows", "pos")] + \
               [("fbuf", ctypes.c_void_p), ("obuf", ctypes.c_void_p), ("frec", ctypes.POINTER(Val)),
                ("orec", ctypes.POINTER(Val))] + [(n, ctypes.c_int64) for n in ("k", "op", "status")] + \
               [("slice", ctypes.c_double), ("nt", ctypes.c_int64)] + \
               [(n, ctypes.c_void_p) for n in ("trec", "cells", "tlast", "rowc", "arena")] + \
               [(n, ctypes.c_int64) for n in ("alen", "acap")]


def c_type(buffer: Any) -> int | None:
    """The kernel's code for the element type of a ctypes array, None for anything else (a Python list)."""
    if not isinstance(buffer, ctypes.Array):
        return None
    element = buffer._type_
    code = getattr(element, "_type_", None)
    if code in _CODES:
        return _CODES[code]
    if code in ("i", "I", "l", "L", "q", "Q"):
        return _INTS.get((ctypes.sizeof(element), code.islower()))
    return None


def address(buffer: Any, j: int) -> int:
    return ctypes.addressof(buffer) + j * ctypes.sizeof(buffer._type_)


def _spec(fn: Any) -> tuple[int, int, list[int]] | None:
    """(op kind, function address, the op's integer arguments) of a fast call the kernel can make, else None."""
    if not isinstance(fn, FastFunction):
        return None
    fast = fn.fast
    args = fast.args
    try:
        pointer = ctypes.cast(fast.func, ctypes.c_void_p).value
    except ctypes.ArgumentError:
        return None
    plain = all(isinstance(a, int) and not isinstance(a, bool) for a in args if a is not T and a is not H)
    if pointer is None or not plain:
        return None
    if T not in args and H not in args and len(args) in (4, 5):
        return OP_CALL, pointer, [a & 0xFFFFFFFFFFFFFFFF for a in args]
    if fast.name == "fmi2DoStep" and len(args) == 4 and args[1:3] == (T, H):
        return OP_STEP2, pointer, [args[0], args[3]]
    if fast.name == "fmi3DoStep" and len(args) == 8 and args[1:3] == (T, H):
        return OP_STEP3, pointer, [args[0], args[3], *args[4:]]
    return None


class Operations:
    """The kernel's rows, the plan op of each row (`entries`; None for a callback), the linear-input histories the
    kernel keeps in C arrays.

    A component with a NativeStep is stepped through its C function: the kernel writes its `inputs`, reads its
    `outputs` (wherever the plan reads it from), and `native_reads` are the plan's readers to refresh after a run."""

    def __init__(self, plan: StepPlan, python: Any) -> None:
        self.plan = plan
        self.rows: list[Row] = []
        self.entries: list[Any] = []
        self.keep: list[Any] = []
        self.histories: dict[int, tuple[list[float], Any]] = {}   # id -> (the plan's list, the kernel's copy)
        self.natives: dict[int, Any] = {}
        self.native_reads: dict[int, Any] = {}      # id of a native component's reader buffer -> its fetch
        self._own_fetch: set[int] = set()           # ids of a native component's readers that keep their fetch
        self.texts: dict[int, TextReader] = {}      # id of an FMU's String or Binary reader list fetched in C
        self.fallbacks: dict[int, tuple[int, TextReader]] = {}   # an OP_TEXT row -> Python's block for its op
        self._redirect: dict[tuple[int, int], tuple[int, int]] = {}
        self.python = python
        for c in plan.components:
            if not self._native(c):
                self._redirect.update(python.mirror(c))
        for op in plan.ops:
            get = getattr(op.fn, "text_get", None) if isinstance(op, Fetch) else None
            if get is not None and op.comp not in self.natives:
                self.texts[id(op.read.buffer)] = TextReader(op.read.buffer, get, load_kernel())
                self.native_reads[id(op.read.buffer)] = self.texts[id(op.read.buffer)].to_python
        python.native_readers(self.native_reads)   # a called-back op reading a native component refreshes it first
        back = set()
        for op in plan.ops:
            native = op.comp in self.natives and not (isinstance(op, Fetch) and id(op.read.buffer) in self._own_fetch)
            if isinstance(op, Fetch) and id(op.read.buffer) in self.texts:
                self._text(op)
            elif not native and not self._in_c(op):
                python.add(op)
                back.add(op.comp)
            elif isinstance(op, Move):
                self._move(op)
            elif isinstance(op, Check):
                self._check(op)
            elif not native:
                self._call(op)
            elif isinstance(op, Step):
                self._native_step(op)
        self.close()
        self.called_back = [c.name for c in plan.components if c.index in back]   # some of their ops, at least

    def _add(self, op: Any, kind: int, **fields: Any) -> Row:
        self.close()
        c = self.plan.components[op.comp]
        row = Row(kind=kind, comp=c.index, mult=c.multiplier, H=c.h, **fields)
        self.rows.append(row)
        self.entries.append(op)
        return row

    def close(self, block: int | None = None) -> None:
        """A callback row for the Python ops added since the last row (or for the Python block `block`)."""
        block = self.python.close() if block is None else block
        if block is not None:
            row = Row(kind=OP_CALLBACK, comp=-1, mult=1, fn=self.python.address)
            row.a[0], row.a[1] = block, ctypes.addressof(self.python.finished)
            self.rows.append(row)
            self.entries.append(None)

    def _in_c(self, op: Any) -> bool:
        """Whether the kernel runs op of a component without a NativeStep itself (else a callback runs it): a C call
        on C buffers, a move between C buffers of the same kind (an Enumeration's items are checked in Python), a
        check of C values."""
        if isinstance(op, Move):
            src, dst = self.where(op.src, op.src_index), c_type(op.dst)
            same = src is not None and dst is not None and (src[1] in FLOATS) == (dst in FLOATS)
            if isinstance(op, LinearMove) and dst is not None and not (same and src[1] == dst == T_F64 and
                                                                       c_type(op.derivative) == T_F64):
                self._refuse(op.comp, "a linear input that is not Float64 in C buffers")   # its history is in C
            return same and op.allowed is None
        if isinstance(op, Check):
            return not op.untyped and all(self.where(r.buffer, 0) is not None for r in op.reads)
        return _spec(op.fn) is not None and (not isinstance(op, Fetch) or c_type(op.read.buffer) is not None)

    def _refuse(self, comp: int, why: str) -> None:
        raise NativeUnavailable(f"{self.plan.components[comp].name}: {why}")

    def _call(self, op: Call) -> None:
        kind, pointer, a = _spec(op.fn)     # a C call (_in_c)
        self.keep.append(op.fn.fast)
        row = self._add(op, kind, fn=pointer, nargs=len(a))
        row.a[:len(a)] = a

    def _native(self, c: ComponentPlan) -> bool:
        """c's NativeStep, if it has one (True): where the plan's readers of c find its values in `outputs`."""
        ns = c.component.native_step()
        if ns is None:
            return False
        for a, names in ((ns.state, None), (ns.inputs, ns.input_names), (ns.outputs, ns.output_names)):
            if a.dtype != np.float64 or not a.flags.c_contiguous or (names is not None and len(a) != len(names)):
                self._refuse(c.index, "its native step's arrays are not C-contiguous float64 of the declared length")
        self.natives[c.index] = ns
        self.keep.append(ns)
        for r in c.reads:
            if not all(name in ns.output_names for name in r.names):
                self._own_fetch.add(id(r.buffer))
                continue
            for j, name in enumerate(r.names):
                self._redirect[(id(r.buffer), j)] = (ns.outputs.ctypes.data + 8 * ns.output_names.index(name), T_F64)
            self.native_reads[id(r.buffer)] = r.fetch
        return True

    def where(self, buffer: Any, j: int) -> tuple[int, int] | None:
        """The address and kernel type of the value the plan holds in buffer[j] (None: not in C memory)."""
        if (id(buffer), j) in self._redirect:
            return self._redirect[(id(buffer), j)]
        code = c_type(buffer)
        return None if code is None else (address(buffer, j), code)

    def _move(self, m: Move) -> None:
        """An OP_MOVE or OP_LINEAR; into a native step's inputs for a component with one."""
        ns, src = self.natives.get(m.comp), self.where(m.src, m.src_index)
        if ns is not None:
            name = m.connection.dst_var if m.connection is not None else None
            if name not in ns.input_names or isinstance(m, LinearMove) or src is None or src[1] not in FLOATS:
                self._refuse(m.comp, "its connected inputs are not float values in C into its native step's inputs")
            dst, dst_type = ns.inputs.ctypes.data + 8 * ns.input_names.index(name), T_F64
        else:               # checked by _in_c
            dst, dst_type = address(m.dst, m.dst_index), c_type(m.dst)
        fields = dict(src=src[0], dst=dst, src_type=src[1], dst_type=dst_type, converts=int(m.converts),
                      gain=m.gain, offset=m.offset)
        if not isinstance(m, LinearMove):
            self._add(m, OP_MOVE, **fields)
            return
        previous = self._copy_of(m.previous)
        self._add(m, OP_LINEAR, prev=address(previous, m.dst_index), deriv=address(m.derivative, m.dst_index),
                  ahead=int(m.source_ahead), inv_h=m.inv_h, **fields)

    def _copy_of(self, previous: list[float]) -> Any:
        """The kernel's copy of a linear input's history (one per writer, shared by its moves)."""
        if id(previous) not in self.histories:
            self.histories[id(previous)] = (previous, (ctypes.c_double * len(previous))(*previous))
        return self.histories[id(previous)][1]

    def _text(self, op: Fetch) -> None:
        """An OP_TEXT, and the Python block that fetches in its place when the kernel cannot (texts.py)."""
        reader = self.texts[id(op.read.buffer)]
        row = self._add(op, OP_TEXT, fn=op.fn.text_get.function, nargs=reader.nargs)
        row.a[:6] = reader.args
        self.python.add(op)
        self.fallbacks[len(self.rows) - 1] = (self.python.close(), reader)

    def _native_step(self, op: Step) -> None:
        ns = self.natives[op.comp]
        row = self._add(op, OP_NATIVE, fn=ns.address)
        row.a[:3] = [ns.state.ctypes.data, ns.inputs.ctypes.data, ns.outputs.ctypes.data]

    def _check(self, op: Check) -> None:
        values = [self.where(r.buffer, j) for r in op.reads for j in range(len(r.names))]
        table = (Val * len(values))(*values)
        self.keep.append(table)
        self._add(op, OP_CHECK, src=ctypes.addressof(table), nargs=len(values))
