"""Python components inside a native run: the kernel calls them back through one C function pointer.

Each part of such a component (its moves and flush, its step, its fetch and finite check) is the compiled
step's own generated code (compiled_step._Code), so it computes what the Python step computes; consecutive
parts, in plan order, become one callback. After its fetch, a component's outputs are copied into C mirrors,
which the kernel reads (moves into FMUs, the recorder). What a part raises is kept and raised again in Python
once the kernel has returned; a request to end the run tells the kernel to stop after that step. Signals wait
while the kernel runs (cosim.core.interrupts.held), so an interrupt never lands half-way through a block.
"""
from __future__ import annotations

import ctypes
from typing import Any

from cosim.core.codegen import compile_function
from cosim.core.variables import TYPES
from cosim.master.compiled_step import _Code, _due, _try
from cosim.master.failures import StepFailures
from cosim.master.native.build import NativeUnavailable
from cosim.master.native.tables import T_F64, T_I64
from cosim.master.plan import ComponentPlan, StepPlan

CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int64, ctypes.c_int32)
# what a callback returns; the kernel takes a call that did not set `finished` (an exception escaped it, and ctypes
# returned an undefined value) as UNFINISHED, and stops
UNFINISHED, DONE, FAILED, ENDED = 0, 1, 2, 3


class PythonBlocks:
    """The callback and the blocks of generated code it runs (block `which` at base step k)."""

    def __init__(self, plan: StepPlan, failures: StepFailures) -> None:
        self.code = _Code(plan, failures)
        self.failures = failures
        self.blocks: list[Any] = []
        self.mirrors: list[tuple[Any, Any]] = []    # (the plan's list, its C copy)
        self.error: BaseException | None = None
        self._lines: list[str] = []
        self._copies: dict[int, list[str]] = {}
        self._native_fetch: dict[int, str] = {}     # id of a native component's reader buffer -> its fetch's name
        self._refresh: list[str] = []
        self.finished = (ctypes.c_int32 * 1)()    # set by each call as its last act; the kernel checks it
        self._function = CALLBACK(self._call)
        self.address = ctypes.cast(self._function, ctypes.c_void_p).value

    def mirror(self, c: ComponentPlan) -> dict[tuple[int, int], tuple[int, int]]:
        """C copies of c's reader lists: where the kernel finds each value."""
        where, copies = {}, []
        for g, r in enumerate(c.reads):
            kind = TYPES[c.component.variable(r.names[0]).type].kind
            if kind not in ("float", "integer", "boolean", "enumeration"):
                raise NativeUnavailable(f"{c.name}: its {kind} outputs have no C image")
            ctype, code = (ctypes.c_double, T_F64) if kind == "float" else (ctypes.c_int64, T_I64)
            copy = (ctype * len(r.names))()
            self.mirrors.append((r.buffer, copy))
            key = f"mr{c.index}g{g}"
            self.code.env[key] = copy
            source = f"r{c.index}" if g == 0 else f"r{c.index}g{g}"
            copies += [f"{key}[{j}] = {source}[{j}]" for j in range(len(r.names))]
            where.update({(id(r.buffer), j): (ctypes.addressof(copy) + j * ctypes.sizeof(ctype), code)
                          for j in range(len(r.names))})
        self._copies[c.index] = copies
        return where

    def native_readers(self, fetches: dict[int, Any]) -> None:
        """The readers of native components (the kernel does not fill them during a run), by buffer id."""
        for q, (key, fetch) in enumerate(fetches.items()):
            self.code.env[f"nf{q}"] = fetch
            self._native_fetch[key] = f"nf{q}"

    def add(self, c: ComponentPlan, part: str) -> None:
        """One part of c (`_moves`, `_step` or `_fetches`) at the end of the current block."""
        code = self.code
        if part == "_moves":
            lines = _try(c, code.move_lines(c))
            fetch = self._native_fetch
            stale = [fetch[id(m.src)] for w in c.writes for m in w.moves if id(m.src) in fetch]
            self._refresh += [f"{name}()" for name in dict.fromkeys(stale) if f"{name}()" not in self._refresh]
        elif part == "_step":
            lines = _try(c, code.step_lines(c))
        else:
            lines = _try(c, code.fetch_lines(c)) + self._copies[c.index]
        self._lines += _due(c, lines)

    def close(self) -> int | None:
        """The lines added since the last close as one block; its number (None: no lines)."""
        if not self._lines:
            return None
        body, self._lines, self._refresh = ["t = t0 + k * h", *self._refresh, *self._lines], [], []
        self.blocks.append(compile_function("block", ["k"], body, self.code.env, "<cosim-step-callback>"))
        return len(self.blocks) - 1

    def sync(self) -> None:
        """The mirrors from the plan's lists (before a run: a checkpoint may have restored them)."""
        for values, copy in self.mirrors:
            copy[:] = values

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
