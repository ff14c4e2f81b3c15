"""Signals that end a run (Ctrl-C, SIGTERM, SIGHUP, the time limit's SIGALRM) as exceptions raised where the data is
whole, and a watchdog for the signal that cannot be taken because the main thread is stuck in a call into C.

Inside `handled()` (the CLI's commands, every Execution in the main thread) SIGINT raises KeyboardInterrupt and
SIGTERM / SIGHUP raise Interrupted, at whatever line of Python runs, except inside a `held` block (the native kernel
and its Python callbacks, the recorder writing a chunk): there the signal waits and is raised where the block calls
raise_pending() (between two steps) or when it ends. A signal raised inside a ctypes callback would be printed and
dropped by ctypes, and one raised half-way through a chunk of CSV text would have it written twice.

A signal the main thread does not take within GRACE seconds means it is inside a call into C that does not return
(an FMU's doStep that hangs): the watchdog thread, woken through signal.set_wakeup_fd, then runs the emergency hooks
(the recorder writes its complete rows and names the call; temporary folders are removed), prints what happened
and ends the process with the signal's exit code (124 for the time limit), under the CLI (handled(end_stuck=True)).
A signal taken but held for HELD_GRACE seconds (Python code looping inside a held block) is raised in the main
thread by the watchdog.
"""
from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

GRACE = float(os.environ.get("COSIM_INTERRUPT_GRACE", "2.0"))   # s a signal may wait before the watchdog acts
HELD_GRACE = 0.5    # s a signal may wait in a held block (normally a few ms: the kernel returns every 2 ms)
ENDING = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
EXIT_TIMEOUT = 124


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP ended the run: handled as Ctrl-C (rows kept, everything freed), exit code 128 + signum."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"terminated by {signal.Signals(signum).name}")


def exit_code(exc: BaseException) -> int:
    """The exit code of a process that ends with this interruption (the shell's 128 + signal number)."""
    if isinstance(exc, Interrupted):
        return 128 + exc.signum
    return getattr(exc, "exit_code", 128 + signal.SIGINT)


class _Overdue(KeyboardInterrupt):
    """Raised in the main thread by the watchdog when a held signal waited HELD_GRACE seconds (Python code that never
    reaches the end of its held block: a Python component that loops forever, called back from the kernel); the
    held block turns it into the signal's own exception."""


# held blocks ----------------------------------------------------------------------------------------------------
_state: dict[str, Any] = {"depth": 0, "pending": None, "taken": 0, "end_stuck": False}
# the code of functions that hold signals around a call into C which takes them itself soon (the native kernel's
# loop): a main thread in there is in C, and the exception is not forced into it
C_CALLERS: set[Any] = set()
_emergency: list[Callable[[], str | None]] = []


class _Held:
    """`with held:` signals wait until the block ends (or until it calls raise_pending())."""

    def __enter__(self) -> None:
        _state["depth"] += 1

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> bool:
        _state["depth"] -= 1
        if not _state["depth"] and _state["pending"] is not None and (kind is None or issubclass(kind, _Overdue)):
            raise_pending()
        return False


held = _Held()


def raise_pending() -> None:
    """Raise the signal that waited in a held block, if any (the caller is at a point where the data is whole)."""
    pending, _state["pending"] = _state["pending"], None
    if pending is not None:
        raise pending


def deliver(exc: BaseException, signum: int | None = None, frame: Any = None) -> None:
    """What a signal handler calls: raise `exc` now, or keep it for the end of the held block. Inside a finalizer
    (`__del__`), where Python prints and drops an exception, the signal is sent again a moment later."""
    _state["taken"] += 1
    if _state["depth"]:
        if _state["pending"] is None:
            _state["pending"] = exc
        return
    if signum is not None and _in_finalizer(frame):
        threading.Timer(0.01, os.kill, (os.getpid(), signum)).start()
        return
    raise exc


def _in_finalizer(frame: Any) -> bool:
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _on_signal(signum: int, frame: Any) -> None:
    deliver(KeyboardInterrupt() if signum == signal.SIGINT else Interrupted(signum), signum, frame)


# installing the handlers ----------------------------------------------------------------------------------------
_installed: list[Any] = []


@contextmanager
def handled(end_stuck: bool = False) -> Iterator[None]:
    """Our handlers for SIGINT, SIGTERM and SIGHUP (where Python's defaults are in place) and the watchdog, for the
    duration of the block; nothing outside the main thread or inside another handled() block. `end_stuck`: the
    watchdog ends the process when the main thread is stuck in C (the CLI; a sweep's worker leaves that to its
    master, which replaces it)."""
    if _installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["end_stuck"] = end_stuck
    previous = {}
    for signum in ENDING:
        current = signal.getsignal(signum)
        if current is (signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL):
            previous[signum] = signal.signal(signum, _on_signal)
    watching = _Watchdog.attach()
    _installed.append(previous)
    try:
        yield
    finally:
        _installed.clear()
        if watching:
            signal.set_wakeup_fd(-1)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        _state["depth"], _state["pending"] = 0, None


def on_emergency(hook: Callable[[], str | None]) -> Callable[[], None]:
    """Run `hook` when the watchdog ends the process (it may write files; what it returns is printed); the
    function returned removes the hook."""
    _emergency.append(hook)
    return lambda: _emergency.remove(hook) if hook in _emergency else None


def call_in_progress() -> str:
    """The component method the main thread is in now (its innermost frame with a `self` that has a name and a
    do_step), for a call that does not return."""
    frame = sys._current_frames().get(threading.main_thread().ident)
    while frame is not None:
        obj = frame.f_locals.get("self")
        if isinstance(getattr(obj, "name", None), str) and hasattr(obj, "do_step"):
            return f"component {obj.name!r} did not return from {frame.f_code.co_name}"
        frame = frame.f_back
    return "a call into native code did not return"


class _Watchdog:
    """The thread that reads the signal numbers Python's C handler writes to the wakeup socket (one per process,
    started on first use; handled() points the wakeup fd at it while it is active)."""

    writer: socket.socket | None = None

    @classmethod
    def attach(cls) -> bool:
        if cls.writer is None:
            reader, cls.writer = socket.socketpair()
            cls.writer.setblocking(False)
            threading.Thread(target=cls._watch, args=(reader,), name="cosim-signal-watchdog", daemon=True).start()
        try:
            previous = signal.set_wakeup_fd(cls.writer.fileno(), warn_on_full_buffer=False)
        except (ValueError, OSError):
            return False
        if previous != -1:           # someone else (asyncio) owns the wakeup fd: leave it to them
            signal.set_wakeup_fd(previous)
            return False
        return True

    @staticmethod
    def _watch(reader: socket.socket) -> None:
        seen = _state["taken"]
        alarm = getattr(signal, "SIGALRM", -1)
        while True:
            data = reader.recv(64)
            ending = [b for b in data if b in ENDING or b == alarm]
            if not ending:
                continue
            deadline = time.monotonic() + GRACE
            while _state["taken"] == seen and time.monotonic() < deadline:
                time.sleep(0.02)
            if _state["taken"] == seen and _state["end_stuck"]:
                _end_process(ending[0])
            seen = _state["taken"]
            deadline = time.monotonic() + HELD_GRACE
            while _state["pending"] is not None and time.monotonic() < deadline:
                time.sleep(0.02)
            main = threading.main_thread().ident
            frame = sys._current_frames().get(main)
            if _state["pending"] is not None and frame is not None and frame.f_code not in C_CALLERS:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(main), ctypes.py_object(_Overdue))


def _end_process(signum: int) -> None:
    """The main thread did not take the signal: write what can be written, say why, and exit."""
    timeout = signum == getattr(signal, "SIGALRM", None)
    what = "the run reached its time limit (--timeout)" if timeout else \
        "interrupted" if signum == signal.SIGINT else f"terminated by {signal.Signals(signum).name}"
    lines = []
    for hook in reversed(_emergency):
        try:
            said = hook()
        except Exception as exc:     # the process ends anyway: say what could not be done
            said = f"could not finish writing the results: {type(exc).__name__}: {exc}"
        if said:
            lines.append(said)
    detail = "; ".join(lines) or "a call into native code (an FMU) did not return"
    sys.stderr.write(f"error: {what}, but the run could not stop within {GRACE:g} s: {detail}. A component whose "
                     "calls may not return belongs in its own process: set isolate = true in its table "
                     "(then its calls have a timeout)\n")
    sys.stderr.flush()
    os._exit(EXIT_TIMEOUT if timeout else 128 + signum)


def die_with_parent(parent: int | None = None) -> None:
    """Linux: this process is killed when its parent dies, even while it is stuck in C holding the GIL (where a
    thread watching the parent cannot run); it exits at once if the parent is already gone. Elsewhere nothing.
    The kernel sends the signal when the parent's thread that started this process ends: call it only in a
    process started from its parent's main thread."""
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGKILL, 0, 0, 0)     # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != (parent or os.getppid()) or os.getppid() == 1:
        os._exit(1)
