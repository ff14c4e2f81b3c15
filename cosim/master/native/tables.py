"""The step plan as the kernel's table of operations (kernel.c's op_t), in the order the Python step runs them.

Gauss-Seidel: per component its moves and flushes, its step, its fetches and the finite check; Jacobi: every
component's moves and flushes, then every step, then every fetch (compiled_step.py, the same order). An FMU is
driven through its fast calls, a component with a NativeStep through its C function; any other component's parts
go to Python callbacks (callbacks.py). What the kernel cannot run at all (mismatched buffers, a callback that
cannot be mirrored) makes Operations raise NativeUnavailable with the component and the reason.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.core.component import FastFunction, H, T
from cosim.master.native.build import NativeUnavailable
from cosim.master.plan import ComponentPlan, LinearMove, StepPlan

(T_F64, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL) = range(11)
(OP_MOVE, OP_LINEAR, OP_CALL, OP_STEP2, OP_STEP3, OP_CHECK, OP_NATIVE, OP_CALLBACK) = range(8)
FLOATS = (T_F64, T_F32)
_CODES = {"d": T_F64, "f": T_F32, "b": T_I8, "B": T_U8, "h": T_I16, "H": T_U16, "?": T_BOOL}
_INTS = {(4, True): T_I32, (4, False): T_U32, (8, True): T_I64, (8, False): T_U64}


class Val(ctypes.Structure):
    _fields_ = [("p", ctypes.c_void_p), ("type", ctypes.c_int64)]


class Op(ctypes.Structure):
    _fields_ = [(n, ctypes.c_int32) for n in ("kind", "comp", "mult", "src_type", "dst_type", "converts", "ahead",
                                              "nargs")] + \
               [(n, ctypes.c_void_p) for n in ("fn", "src", "dst", "prev", "deriv")] + \
               [("a", ctypes.c_uint64 * 6)] + [(n, ctypes.c_double) for n in ("gain", "offset", "inv_h", "H")]


class Kernel(ctypes.Structure):
    _fields_ = [("nops", ctypes.c_int64), ("ops", ctypes.POINTER(Op)), ("t0", ctypes.c_double),
                ("h", ctypes.c_double)] + [(n, ctypes.c_int64) for n in ("every", "nf", "no", "rows", "pos")] + \
               [("fbuf", ctypes.c_void_p), ("obuf", ctypes.c_void_p), ("frec", ctypes.POINTER(Val)),
                ("orec", ctypes.POINTER(Val))] + [(n, ctypes.c_int64) for n in ("k", "op", "status")] + \
               [("slice", ctypes.c_double)]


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


@dataclass
class Entry:
    """What Python needs to know about one operation when the kernel stops at it."""

    comp: int
    name: str = ""                 # the FMI function, for a status error
    fast: Any = None               # the FastCall (fmi3DoStep: its flags and on_flag)
    native: Any = None             # the NativeStep of an OP_NATIVE


class Operations:
    """The ops table, the Python side of each op, the linear-input histories the kernel keeps in C arrays.

    A component with a NativeStep is stepped through its C function: the kernel writes its `inputs`, reads its
    `outputs` (wherever the plan reads it from), and `native_reads` are the plan's readers to refresh after a run."""

    def __init__(self, plan: StepPlan, input_names: Callable[[str], list[str]], python: Any = None) -> None:
        self.plan = plan
        self.ops: list[Op] = []
        self.entries: list[Entry] = []
        self.keep: list[Any] = []
        self.histories: list[tuple[list[float], Any]] = []   # (the plan's list, the kernel's copy)
        self._history: dict[int, Any] = {}
        self.natives: dict[int, Any] = {}
        self.native_reads: list[Any] = []
        self._redirect: dict[tuple[int, int], tuple[int, int]] = {}
        self._input_names = input_names
        self.python = python
        self.called_back: list[str] = []
        for c in plan.components:
            self._native(c)
        for c in plan.components:
            why = None if c.index in self.natives else self._not_drivable(c)
            if why is not None and python is None:
                self._refuse(c, why)
            if why is not None:
                self.called_back.append(c.name)
                self._redirect.update(python.mirror(c))
        if self.called_back:    # a called-back component reading a native one refreshes that reader first
            python.native_readers({id(r.buffer): r.fetch for c in plan.components if c.index in self.natives
                                   for r in c.reads})
        parts = (self._moves, self._step, self._fetches)
        for c, part in ([(c, p) for c in plan.components for p in parts] if plan.gauss_seidel else
                        [(c, p) for p in parts for c in plan.components]):
            if c.name in self.called_back:
                python.add(c, part.__name__)
            else:
                part(c)
        self._close()

    def _add(self, c: ComponentPlan, kind: int, entry: Entry | None = None, **fields: Any) -> Op:
        self._close()
        op = Op(kind=kind, comp=c.index, mult=c.multiplier, H=c.h, **fields)
        self.ops.append(op)
        self.entries.append(entry or Entry(c.index))
        return op

    def _close(self) -> None:
        """The Python parts added since the last op, as one callback op."""
        block = self.python.close() if self.python is not None else None
        if block is not None:
            op = Op(kind=OP_CALLBACK, comp=-1, mult=1, fn=self.python.address)
            op.a[0], op.a[1] = block, ctypes.addressof(self.python.finished)
            self.ops.append(op)
            self.entries.append(Entry(-1))

    def _not_drivable(self, c: ComponentPlan) -> str | None:
        """Why the kernel cannot drive c itself (None: it can)."""
        for w in c.writes:
            if c_type(w.buffer) is None:
                return "its inputs are not in C buffers"
            if any(m.allowed is not None for m in w.moves):
                return "an input is an Enumeration whose items Python checks"
            for fn in (w.flush, w.derivative_flush):
                if fn is not None and _spec(fn) is None:
                    return "its inputs are set by Python code"
        if _spec(c.step) is None:
            return "its step is Python code"
        for r in c.reads:
            if c_type(r.buffer) is None or _spec(r.fetch) is None:
                return "its outputs are not read into C buffers"
        return None

    def _refuse(self, c: ComponentPlan, why: str) -> None:
        raise NativeUnavailable(f"{c.name}: {why}")

    def _call(self, c: ComponentPlan, fn: Any, what: str) -> None:
        spec = _spec(fn)
        if spec is None:
            self._refuse(c, f"its {what} is not a C call the kernel knows")
        kind, pointer, a = spec
        self.keep.append(fn.fast)
        op = self._add(c, kind, Entry(c.index, fn.fast.name, fn.fast), fn=pointer, nargs=len(a))
        op.a[:len(a)] = a

    def _native(self, c: ComponentPlan) -> None:
        """c's NativeStep, if it has one: where the plan's readers of c find its values in `outputs`."""
        ns = c.component.native_step()
        if ns is None:
            return
        for a, names in ((ns.state, None), (ns.inputs, ns.input_names), (ns.outputs, ns.output_names)):
            if a.dtype != np.float64 or not a.flags.c_contiguous or (names is not None and len(a) != len(names)):
                self._refuse(c, "its native step's arrays are not C-contiguous float64 of the declared length")
        self.natives[c.index] = ns
        self.keep.append(ns)
        for r in c.reads:
            for j, name in enumerate(r.names):
                if name not in ns.output_names:
                    self._refuse(c, f"{name} is read but is no output of its native step")
                self._redirect[(id(r.buffer), j)] = (ns.outputs.ctypes.data + 8 * ns.output_names.index(name), T_F64)
            self.native_reads.append(r.fetch)

    def where(self, buffer: Any, j: int) -> tuple[int, int] | None:
        """The address and kernel type of the value the plan holds in buffer[j] (None: not in C memory)."""
        if (id(buffer), j) in self._redirect:
            return self._redirect[(id(buffer), j)]
        code = c_type(buffer)
        return None if code is None else (address(buffer, j), code)

    def _native_moves(self, c: ComponentPlan, ns: Any) -> None:
        names = self._input_names(c.name)
        moves = [m for w in c.writes for m in w.moves]
        if len(c.writes) > 1 or len(moves) != len(names) or any(n not in ns.input_names for n in names):
            self._refuse(c, "its connected inputs are not the Float64 inputs of its native step")
        for m, name in zip(moves, names):
            src = self.where(m.src, m.src_index)
            if src is None or src[1] not in FLOATS or isinstance(m, LinearMove):
                self._refuse(c, "an input connected from a value that is not in C memory")
            dst = ns.inputs.ctypes.data + 8 * ns.input_names.index(name)
            self._add(c, OP_MOVE, src=src[0], src_type=src[1], dst=dst, dst_type=T_F64, converts=int(m.converts),
                      gain=m.gain, offset=m.offset)

    def _moves(self, c: ComponentPlan) -> None:
        if c.index in self.natives:
            self._native_moves(c, self.natives[c.index])
            return
        for w in c.writes:
            dst_type = c_type(w.buffer)
            if dst_type is None:
                self._refuse(c, "its inputs are not in C buffers")
            for m in w.moves:
                src = self.where(m.src, m.src_index)
                if src is None or (src[1] in FLOATS) != (dst_type in FLOATS):
                    self._refuse(c, "an input connected from a value that is not in a C buffer")
                src_type = src[1]
                fields = dict(src=src[0], dst=address(w.buffer, m.dst_index),
                              src_type=src_type, dst_type=dst_type, converts=int(m.converts), gain=m.gain,
                              offset=m.offset)
                if isinstance(m, LinearMove):
                    if src_type != T_F64 or dst_type != T_F64 or c_type(m.derivative) != T_F64:
                        self._refuse(c, "a linear input that is not Float64 in C buffers")
                    previous = self._copy_of(m.previous)
                    self._add(c, OP_LINEAR, prev=address(previous, m.dst_index),
                              deriv=address(m.derivative, m.dst_index), ahead=int(m.source_ahead),
                              inv_h=m.inv_h, **fields)
                else:
                    self._add(c, OP_MOVE, **fields)
            self._call(c, w.flush, "input flush")
            if w.derivative_flush is not None:
                self._call(c, w.derivative_flush, "input-derivative flush")

    def _copy_of(self, previous: list[float]) -> Any:
        if id(previous) not in self._history:
            copy = (ctypes.c_double * len(previous))(*previous)
            self._history[id(previous)] = copy
            self.histories.append((previous, copy))
        return self._history[id(previous)]

    def _step(self, c: ComponentPlan) -> None:
        ns = self.natives.get(c.index)
        if ns is None:
            self._call(c, c.step, "step")
            return
        op = self._add(c, OP_NATIVE, Entry(c.index, native=ns), fn=ns.address)
        op.a[:3] = [ns.state.ctypes.data, ns.inputs.ctypes.data, ns.outputs.ctypes.data]

    def _fetches(self, c: ComponentPlan) -> None:
        values = []
        for r in c.reads:
            if c.index not in self.natives:
                if c_type(r.buffer) is None:
                    self._refuse(c, "its outputs are not read into C buffers")
                self._call(c, r.fetch, "output fetch")
            if r.checked:
                values += [self.where(r.buffer, j) for j in range(len(r.names))]
        if values:
            table = (Val * len(values))(*values)
            self.keep.append(table)
            self._add(c, OP_CHECK, src=ctypes.addressof(table), nargs=len(values))

    def table(self) -> Any:
        ops = (Op * len(self.ops))(*self.ops)
        self.keep.append(ops)
        return ops
