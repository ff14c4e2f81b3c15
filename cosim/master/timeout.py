"""The wall-clock limit of a run: SIGALRM in the main thread (delivered as cosim.core.interrupts delivers every signal
that ends a run), deadline checks between chunks elsewhere."""
from __future__ import annotations

import signal
import threading
import time as _time
from typing import Any

from cosim.core.interrupts import EXIT_TIMEOUT, deliver


class RunTimeout(KeyboardInterrupt):
    """A run went past its wall-clock limit (Execution.timeout). An interruption, like Ctrl-C: the rows
    computed so far are kept, and `time` is the simulation time reached."""

    exit_code = EXIT_TIMEOUT

    def __init__(self, limit: float, time: float | None = None) -> None:
        super().__init__(f"the run reached its time limit of {limit:g} s (wall clock)")
        self.limit = limit
        self.time = time


class WallClockLimit:
    """arm() starts the limit, disarm() ends it. SIGALRM interrupts Python code anywhere (a component that
    never returns) in the main thread; elsewhere (Dask worker threads) the loop calls check() between
    chunks of steps. A limit of None does nothing."""

    def __init__(self, limit: float | None, since: float | None = None) -> None:
        """`since`: the perf_counter() time the limit counts from (default: when armed)."""
        self.limit = limit
        self.since = since
        self.deadline: float | None = None
        self._previous: tuple[Any, ...] = ()

    def arm(self) -> None:
        now = _time.perf_counter()
        self.deadline = None if self.limit is None else (now if self.since is None else self.since) + self.limit
        if self.limit is None or not hasattr(signal, "setitimer") or \
                threading.current_thread() is not threading.main_thread():
            return
        limit = self.limit

        def expired(signum: int, frame: Any) -> None:
            deliver(RunTimeout(limit), signum, frame)

        self._previous = (signal.signal(signal.SIGALRM, expired),)
        signal.setitimer(signal.ITIMER_REAL, max(self.deadline - now, 1e-3))

    def check(self) -> None:
        if self.deadline is not None and _time.perf_counter() > self.deadline:
            raise RunTimeout(self.limit)

    def disarm(self) -> None:
        if self._previous:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._previous[0])
            self._previous = ()
        self.deadline = None

    def __enter__(self) -> "WallClockLimit":
        self.arm()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.disarm()
