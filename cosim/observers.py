"""Observers: told when a run starts, after every base step and when it ends. The recorder is one."""
from __future__ import annotations

from array import array
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from .codegen import compile_function


class Observer:
    """Base class: override what you need. ``observe`` must be cheap; it runs every base step."""

    def start(self, execution: Any) -> None:
        """Called once after initialisation; values at the start time are readable."""

    def observe(self, k: int) -> None:
        """Called after base step k, with values at t_(k+1)."""

    def finish(self) -> None:
        """Called once at the end, after success or failure."""


class Recorder(Observer):
    """Stores chosen signals into preallocated chunks and streams each full chunk to CSV.

    Rows are written and flushed chunk by chunk, so when a run fails every row computed before the
    failing step is on disk. ``every`` records every k-th base step (the start time is always kept).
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
        self.fmt = f"%.{precision}g"
        self._chunks: list[np.ndarray] = []
        self._file: TextIO | None = None
        self.rows_written = 0
        self.observe: Callable[[int], None] = lambda k: None
        # record_at(t): the current values as one row at time t, whatever `every` says (the last row of a
        # run that a component ended early)
        self.record_at: Callable[[float], None] = lambda t: None

    def start(self, execution: Any) -> None:
        alg = execution.algorithm
        exp = execution.experiment
        ncol = len(self.columns)
        self._ncol = ncol
        self._buffer = array("d", bytes(8 * ncol * self.chunk_rows))
        self._pos = [0]
        if self.csv is not None:
            self.csv.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.csv, "w", newline="")
            self._file.write(",".join(self.columns) + "\n")
        env: dict[str, Any] = {"a": self._buffer, "pos": self._pos, "t0": float(exp.start), "h": float(exp.step),
                               "N": self.chunk_rows, "flush": self._flush_chunk}
        lines = []
        for j, (c, v) in enumerate(self.signals, start=1):
            slot = alg.slots.get((c, v))
            if slot is not None:
                key = f"b{j}"
                env[key] = slot[0]
                lines.append(f"a[o + {j}] = {key}[{slot[1]}]")
            else:
                key = f"g{j}"
                comp = execution.system.component(c)
                env[key] = (lambda comp=comp, v=v: float(comp.get([v])[0]))
                lines.append(f"a[o + {j}] = {key}()")
        guard = [f"if (k + 1) % {self.every}:", "    return"] if self.every > 1 else []
        body = guard + ["i = pos[0]", f"o = i * {ncol}", "a[o] = t0 + (k + 1) * h", *lines,
                        "i += 1", "pos[0] = i", "if i == N:", "    flush()"]
        self.observe = compile_function("observe", ["k"], body, env, "<cosim-recorder>")
        self.record_at = compile_function("record_at", ["t"], ["i = pos[0]", f"o = i * {ncol}", "a[o] = t", *lines,
                                                              "i += 1", "pos[0] = i", "if i == N:", "    flush()"],
                                          env, "<cosim-recorder-at>")
        self.observe(-1)   # the start time

    def _flush_chunk(self) -> None:
        rows = self._pos[0]
        if rows == 0:
            return
        block = np.frombuffer(self._buffer, dtype=np.float64, count=rows * self._ncol).reshape(rows, self._ncol)
        if self.keep:
            self._chunks.append(block.copy())
        if self._file is not None:
            np.savetxt(self._file, block, fmt=self.fmt, delimiter=",")
            self._file.flush()
        self.rows_written += rows
        self._pos[0] = 0

    def finish(self) -> None:
        if hasattr(self, "_pos"):
            self._flush_chunk()
        if self._file is not None:
            self._file.close()
            self._file = None

    def dataframe(self):
        """Everything recorded so far as a pandas DataFrame (needs keep=True)."""
        import pandas as pd

        data = np.vstack(self._chunks) if self._chunks else np.empty((0, len(self.columns)))
        return pd.DataFrame(data, columns=self.columns)
