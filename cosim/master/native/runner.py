"""Running chunks of base steps in the native kernel, with the recorder's rows written by the kernel into its
row sink (cosim.master.row_sink).

`NativeRun.run(k, stop)` takes the base steps k .. stop - 1 in C and returns the last step it took. When the
kernel stops at an operation (a bad status, an FMI 3.0 flag, a non-finite output, a failing native component),
the same StepFailures as the Python step decides: it raises the same error, or notes a request to end the run;
then the kernel finishes that step from the next operation, as the Python step does.

Signals wait while the kernel runs (cosim.core.interrupts.held); the kernel returns every SLICE seconds between two
steps, where a pending Ctrl-C, SIGTERM or time limit is raised once the rows of the steps taken are the recorder's.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable
from functools import partial

import numpy as np

from cosim.core import interrupts
from cosim.core.component import FastFunction
from cosim.core.errors import ComponentError
from cosim.core.variables import TYPES
from cosim.master.failures import StepFailures
from cosim.master.native.build import NativeUnavailable, load_kernel
from cosim.master.native.callbacks import ENDED, FAILED, PythonBlocks
from cosim.master.native.tables import FLOATS, T_I64, T_U64, Kernel, Operations, Row, Val
from cosim.master.native.texts import TextChunks, formats_in_c
from cosim.master.plan import StepPlan
from cosim.master.recorder import Recorder
from cosim.master.row_sink import RowSink

R_DONE, R_FULL, R_STATUS, R_FLAG, R_NONFINITE, R_NATIVE, R_CALLBACK, R_YIELD, R_TEXT, R_PYROW, R_MEMORY = range(11)
SLICE = 0.002     # s of wall clock after which the kernel returns between two steps (signals, the time limit)


def csv_text(block: np.ndarray, precision: int) -> str:
    """Rows of floats as CSV text, formatted in C: what np.savetxt(fmt=f"%.{precision}g", delimiter=",") writes."""
    rows, cols = block.shape
    out = ctypes.create_string_buffer(int(rows * cols * (precision + 40)) + 1)    # room for the longest value
    n = load_kernel().cosim_format(np.ascontiguousarray(block).ctypes.data, rows, cols, precision, out, len(out))
    return ctypes.string_at(out, n).decode("ascii")


class NativeRun:
    """The kernel with the tables of one plan; attach(recorder) before the first run (after the recorder's start)."""

    def __init__(self, plan: StepPlan, failures: StepFailures) -> None:
        self.lib = load_kernel()
        self.plan = plan
        self.failures = failures
        self.python = PythonBlocks(plan, failures)
        self.operations = Operations(plan, self.python)
        self.kernel = Kernel(t0=plan.t0, h=plan.h, slice=SLICE)
        self.sink: RowSink | None = None
        self.k = 0        # the step the last run stopped at (an error names it)
        self.check: Callable[[], None] = lambda: None    # the time limit's check outside the main thread (no SIGALRM)
        self._pos0 = 0    # the recorder's position when the current kernel call began
        self._unused = ctypes.c_int64()     # what the kernel copies for a column a callback records
        self._texts_in_c = False            # the recorder's String and Binary columns recorded and formatted in C
        self._put: Callable[[int], None] = lambda i: None   # the recorder writing the text columns of row i
        self._chunks: TextChunks | None = None     # the chunks' texts in C, and where their columns are in a row
        self._text_places: list[int] = []

    def attach(self, recorder: Recorder) -> None:
        """Write the recorder's rows from the kernel into its row sink: float columns into the sink's chunk, the
        others through an int64 chunk copied into its list; NativeUnavailable when a column is not in a C buffer of
        the plan. String and Binary columns fetched in C are recorded and written in C too, for a CSV (texts.py); the
        others by a callback."""
        sink = recorder.sink
        floats, others, objects, texts = [], [], [], []
        for j, (c, v) in enumerate(recorder.signals, start=1):
            slot = self.plan.slots.get((c, v))
            kind = TYPES[sink.types[j]].kind
            where = self.operations.where(*slot) if slot is not None else None
            if kind in ("string", "binary") and slot is not None and isinstance(slot[0], list):
                objects.append(j)     # recorded in C (texts.py) or by a callback (PythonBlocks.record)
                reader = self.operations.texts.get(id(slot[0]))
                texts.append(None if reader is None else reader.address(slot[1]))
                others.append(Val(ctypes.addressof(self._unused), T_I64))
                continue
            if isinstance(slot[0] if slot else None, list) and kind != "float":   # the recorder checks what it gets
                raise NativeUnavailable(f"{c}.{v} ({sink.types[j]}) is recorded from Python")
            if where is None or (kind == "float") != (where[1] in FLOATS) or where[1] == T_U64:   # no int64 image
                raise NativeUnavailable(f"{c}.{v} is not recorded from a C buffer")
            (floats if kind == "float" else others).append(where)
        self.sink = sink
        self._numeric = [q for q, j in enumerate(sink.other_columns) if j not in objects]
        self._frec = (Val * max(1, len(floats)))(*floats)
        self._orec = (Val * max(1, len(others)))(*others)
        self._obuf = np.zeros(max(1, sink.no * sink.rows), dtype=np.int64)
        kern = self.kernel
        kern.every, kern.nf, kern.no, kern.rows = recorder.every, sink.nf, sink.no, sink.rows
        kern.fbuf = sink.floats.buffer_info()[0]
        kern.obuf = self._obuf.ctypes.data
        kern.frec, kern.orec = self._frec, self._orec
        self._texts_in_c = bool(objects) and None not in texts and sink.csv is not None and \
            formats_in_c(sink.types, sink.precision)
        if objects:
            self._put = recorder.object_writer(objects)
        if self._texts_in_c:
            self._trec = (ctypes.c_void_p * len(texts))(*texts)
            kern.trec = ctypes.addressof(self._trec)
            self._chunks = TextChunks(kern, self.lib, sink, objects)
            self._text_places = [sink.other_columns.index(j) for j in objects]
            sink.use_formatter(self._chunks)
        elif objects:     # after every other op
            self.operations.close(self.python.record(self._refreshed(self._put), recorder.every, kern))
        self._table = (Row * len(self.operations.rows))(*self.operations.rows)
        kern.nops, kern.ops = len(self._table), self._table
        if not sink.no:
            sink.use_float_formatter(partial(csv_text, precision=sink.precision))

    def _refreshed(self, put: Callable[[int], None]) -> Callable[[int], None]:
        """put with the lists of the readers fetched in C refreshed first."""
        refresh = [r.to_python for r in self.operations.texts.values()]
        if not refresh:
            return put

        def refreshed(i: int) -> None:
            for f in refresh:
                f()
            put(i)
        return refreshed

    def step(self, k: int) -> None:
        """One base step k, its row recorded (the loop for observers that need every step)."""
        self.run(k, k + 1)

    def run(self, k: int, stop: int) -> int:
        """Base steps k .. stop - 1 (fewer when a component ends the run): the last step taken."""
        ops = self.operations
        for previous, copy in ops.histories.values():
            copy[:] = previous
        self.python.sync()
        for reader in ops.texts.values():
            reader.to_c()
        try:
            with interrupts.held:
                return self._run(k, stop)
        finally:
            for previous, copy in ops.histories.values():
                previous[:] = copy[:]
            for fetch in ops.native_reads.values():    # the readers of native components, for Python
                fetch()

    def _run(self, k: int, stop: int) -> int:
        kern, ended, sink = self.kernel, self.failures.terminations, self.sink
        first, recording, end = 0, 1, stop
        while True:
            kern.pos = self._pos0 = pos = sink.position[0]
            r = self.lib.cosim_run(ctypes.byref(kern), k, end, first, recording)
            self.k = kern.k
            self._rows(pos)
            if r == R_DONE:
                return end - 1
            if r == R_MEMORY:
                raise MemoryError("out of memory for the String and Binary values the native kernel copies")
            if r == R_FULL or r == R_YIELD or r == R_PYROW:
                if r == R_PYROW:
                    self._python_row()
                if sink.position[0] == sink.rows:     # R_FULL, or a Python row that filled the chunk
                    sink.flush()
                if r == R_YIELD:
                    self.k = kern.k + 1             # the step an interruption stops before
                    interrupts.raise_pending()
                    self.check()
                if kern.k + 1 >= end:
                    return kern.k
                k, first = kern.k + 1, 0
                continue
            k = kern.k
            self._stopped(r, kern.op, k)
            first = kern.op + 1        # the rest of step k, as the Python step goes on after a request to end
            if ended:
                recording, end = 0, k + 1

    def call_in_progress(self) -> str:
        """The call the kernel is in now (for one that does not return): the component, the function, the time."""
        kern, plan = self.kernel, self.plan
        op = self.operations.entries[kern.op]
        at = f"at t = {plan.t0 + kern.k * plan.h:.6g} s (step {kern.k})"
        if op is None:
            return f"a Python component called back from the kernel did not return {at}"
        what = "its native step" if op.comp in self.operations.natives else \
            op.fn.fast.name if isinstance(op.fn, FastFunction) else op.fn.text_get.name
        return f"component {plan.components[op.comp].name!r} did not return from {what} {at}"

    def rescue_rows(self) -> None:
        """The rows the kernel wrote in the current call, the recorder's (the call will not return)."""
        self._rows(self._pos0)

    def _python_row(self) -> None:
        """The row the kernel left to Python (a text value only Python holds): its numeric columns as the kernel
        read them, its texts written and checked by the recorder (which raises what the Python step raises)."""
        for reader in self.operations.texts.values():
            reader.to_python()
        sink, i = self.sink, self.kernel.pos
        no = sink.no
        for q in self._numeric:
            sink.objects[i * no + q] = int(self._obuf[i * no + q])
        self._put(i)
        self.kernel.pos = sink.position[0] = i + 1

    def _rows(self, pos: int) -> None:
        """The rows the kernel wrote since `pos`: its position into the sink, other columns into its list (with texts
        written in C, only for rows kept for a DataFrame)."""
        sink, end = self.sink, self.kernel.pos
        if end > pos and (sink.keep or not self._texts_in_c):
            no = sink.no
            for q in self._numeric:
                sink.objects[pos * no + q:end * no:no] = self._obuf[pos * no + q:end * no:no].tolist()
            if self._texts_in_c:
                for q, values in zip(self._text_places, self._chunks.values(pos, end)):
                    sink.objects[pos * no + q:end * no:no] = values
        sink.position[0] = end

    def _stopped(self, reason: int, j: int, k: int) -> None:
        """The kernel stopped at operation j of step k: what the Python step does there (raise, or note an end)."""
        op, failures = self.operations.entries[j], self.failures
        if reason == R_CALLBACK:
            error, self.python.error = self.python.error, None
            if isinstance(error, KeyboardInterrupt):
                interrupts.raise_pending()            # the signal the callback was stopped for
            if error is not None:
                raise error
            if self.kernel.status != ENDED:     # UNFINISHED: an exception escaped the callback (ctypes printed it)
                interrupts.raise_pending()
                raise KeyboardInterrupt("a Python component called back from the kernel was interrupted")
            return                              # ENDED: a Python component asked to end the run
        if reason == R_TEXT:        # Python fetches in the kernel's place (texts.py)
            block, reader = self.operations.fallbacks[j]
            if self.kernel.status > 1:    # the FMU's status: the fetch's error, without calling the FMU again
                failures.fail(op.comp, op.fn.text_get.failed(self.kernel.status))
                return
            if self.python.run_block(k, block) == FAILED:
                error, self.python.error = self.python.error, None
                raise error
            reader.to_c()
            return
        c = self.plan.components[op.comp]
        t = self.plan.t0 + k * self.plan.h
        status = self.kernel.status
        try:
            if reason == R_NONFINITE:
                failures.nonfinite(op.comp)
            elif reason == R_NATIVE:
                native = self.operations.natives[op.comp]
                if native.resume is None:
                    raise ComponentError(f"component {c.name!r}: {native.error(status)}", component=c.name)
                native.resume(status)       # the step finished in Python; the kernel goes on from the next op
            else:                                   # R_STATUS or R_FLAG: a fast call
                fast = op.fn.fast
                if reason == R_STATUS:
                    failures.fail(op.comp, op.status_error(fast.name, status))
                if fast.flags and any(f.value for f in fast.flags):
                    fast.on_flag(t, c.h)
        except BaseException as exc:
            failures.fail(op.comp, exc)


interrupts.C_CALLERS.add(NativeRun._run.__code__)
