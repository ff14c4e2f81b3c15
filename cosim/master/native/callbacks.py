"""Python ops inside a native run: the kernel calls them back through one C function pointer.

The ops the kernel cannot run itself (those of Python components, an FMU's String and Binary sets, and its String
and Binary gets where the kernel does not fetch them: texts.py) are the compiled step's own generated code
(compiled_step.StepCode), so they compute what the Python step computes; consecutive ones, in plan order, become one
callback. After each fetch into a list, its numeric values are copied into C mirrors, which the kernel reads (moves
into FMUs, the recorder). What a part raises is kept and raised again in Python once the kernel has returned; a
request to end the run tells the kernel to stop after that step. Signals wait while the kernel runs
(cosim.core.interrupts.held), so an interrupt never lands half-way through a block.
"""
from __future__ import annotations

import ctypes
import itertools
from collections.abc import Callable
from typing import Any

from cosim.core.codegen import compile_function
from cosim.core.variables import TYPES
from cosim.master.compiled_step import StepCode, due, guarded
from cosim.master.failures import StepFailures
from cosim.master.native.tables import T_F64, T_I64, address
from cosim.master.plan import ComponentPlan, Fetch, Move, Op, StepPlan

CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int64, ctypes.c_int32)
# what a callback returns; the kernel takes a call that did not set `finished` (an exception escaped it, and ctypes
# returned an undefined value) as UNFINISHED, and stops
UNFINISHED, DONE, FAILED, ENDED = 0, 1, 2, 3


class PythonBlocks:
    """The callback and the blocks of generated code it runs (block `which` at base step k)."""

    def __init__(self, plan: StepPlan, failures: StepFailures) -> None:
        self.code = StepCode(plan, failures)
        self.failures = failures
        self.blocks: list[Any] = []
        self.mirrors: list[tuple[Any, Any]] = []    # (the plan's list, its C copy)
        self.error: BaseException | None = None
        self._ops: list[Op] = []
        self._copies: dict[int, list[str]] = {}     # id of a reader buffer -> the lines copying it to its mirror
        self._native_fetch: dict[int, str] = {}     # id of a native component's reader buffer -> its fetch's name
        self.finished = (ctypes.c_int32 * 1)()    # set by each call as its last act; the kernel checks it
        self._function = CALLBACK(self._call)
        self.address = ctypes.cast(self._function, ctypes.c_void_p).value

    def mirror(self, c: ComponentPlan) -> dict[tuple[int, int], tuple[int, int]]:
        """C copies of c's numeric reader lists: where the kernel finds each value (String and Binary values stay
        in Python lists: what reads them is called back; the recorder's columns are copied in C (texts.py) or
        recorded through record())."""
        where = {}
        for g, r in enumerate(c.reads):
            kind = TYPES[c.component.variable(r.names[0]).type].kind
            if not isinstance(r.buffer, list) or kind in ("string", "binary"):
                continue
            ctype, code = (ctypes.c_double, T_F64) if kind == "float" else (ctypes.c_int64, T_I64)
            copy = (ctype * len(r.names))()
            self.mirrors.append((r.buffer, copy))
            key = f"mr{c.index}g{g}"
            self.code.env[key] = copy
            source = self.code.name(r.buffer)
            self._copies[id(r.buffer)] = [f"{key}[{j}] = {source}[{j}]" for j in range(len(r.names))]
            where.update({(id(r.buffer), j): (address(copy, j), code) for j in range(len(r.names))})
        return where

    def native_readers(self, fetches: dict[int, Any]) -> None:
        """The readers of native components (the kernel does not fill them during a run), by buffer id."""
        for q, (key, fetch) in enumerate(fetches.items()):
            self.code.env[f"nf{q}"] = fetch
            self._native_fetch[key] = f"nf{q}"

    def add(self, op: Op) -> None:
        """One op at the end of the current block."""
        self._ops.append(op)

    def close(self) -> int | None:
        """The ops added since the last close as one block; its number (None: no ops)."""
        if not self._ops:
            return None
        code, lines, refresh = self.code, [], []
        for multiplier, ops in itertools.groupby(self._ops, key=lambda op: op.multiplier):
            group = []
            for op in ops:
                group += guarded(op, code.lines(op))
                if isinstance(op, Fetch):
                    group += self._copies.get(id(op.read.buffer), [])
                elif isinstance(op, Move) and id(op.src) in self._native_fetch:
                    refresh.append(f"{self._native_fetch[id(op.src)]}()")
            lines += due(multiplier, group)
        self._ops = []
        body = ["t = t0 + k * h", *dict.fromkeys(refresh), *lines]
        self.blocks.append(compile_function("block", ["k"], body, code.env, "<cosim-step-callback>"))
        return len(self.blocks) - 1

    def record(self, put: Callable[[int], None], every: int, kernel: Any) -> int:
        """A block, after each step's ops, writing the recorder's columns in Python (put) into the row the kernel
        writes next, at the steps it records; its number."""
        self.code.env.update(put=put, kern=kernel, ended=self.failures.terminations)
        lines = [f"if ended or (k + 1) % {every}:", "    return", "put(kern.pos)"]
        self.blocks.append(compile_function("record", ["k"], lines, self.code.env, "<cosim-record-callback>"))
        return len(self.blocks) - 1

    def sync(self) -> None:
        """The mirrors from the plan's lists (before a run: a checkpoint may have restored them)."""
        for values, copy in self.mirrors:
            copy[:] = values

    def run_block(self, k: int, which: int) -> int:
        """Block `which` at step k, called from Python (an op the kernel left to Python): what a callback returns."""
        return self._call(k, which)

    def _call(self, k: int, which: int) -> int:
        finished = self.finished
        try:
            self.blocks[which](k)
        except BaseException as exc:      # raised again in Python by the run (nothing may cross into C)
            self.error = exc
            finished[0] = 1
            return FAILED
        finished[0] = 1
        return ENDED if self.failures.terminations else DONE
