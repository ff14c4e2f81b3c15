"""Out-of-process FMUs: a Component that hosts an FMUComponent in its own worker process.

A segfault, abort(), exit() or endless loop inside the FMU then kills or stalls only the worker; the
master sees the dead process (exit code or signal name) or a per-call timeout, and raises a
ComponentError naming the component, so the execution frees everything and keeps the CSV rows.
The worker is a fresh interpreter (subprocess, POSIX ``pass_fds`` for its pipe ends), never a fork
of the master, and its temporary files live in a folder the master removes even after a crash.

Channel. Numbers never travel through the pipe: every reader, writer and derivative writer is a
region of typed C values (the FMU's own C type) in a file mapped by both processes (``channel.bin``
in the component's temporary folder), and the master's buffers are ctypes arrays over that mapping,
so the compiled step writes inputs and reads outputs exactly as it does in process (String and
Binary values, which are not C numbers, go through the pipe). A step is then a command plus an
acknowledgement. Two ways to signal it are implemented (``channel = "pipe" | "shm"``):

* ``pipe``: a one-byte message over a pipe and a one-byte reply; both processes block in the kernel.
* ``shm``: sequence counters in the mapped header; each side spins on them only while spinning pays
  (_SpinPolicy: a spin that does not see the other side within its bounded period, MASTER_SPIN_SECONDS
  or SPIN_SECONDS, costs credit). Without credit the master sends the command over the pipe and
  blocks for the reply, the worker blocks on the pipe too (it answers whichever way the command came),
  and an occasional probe spin finds out whether spinning pays again. A worker asleep on the pipe is
  woken by a byte when the master sees its flag (blocking waits are sliced to 1-2 ms and the master
  re-sends the wake-up, so a missed one costs at most a slice).

Idle, a blocking pipe round trip pays the kernel's wake-up latency on both sides; spinning avoids it.
Busy, spinning processes take each other's time slices (a yield can hand the core to another process
for a whole slice), so a fixed spin is many times slower than the pipe, and the adaptive one falls
back to it. docs/robustness.md has the table of benchmarks/isolation_overhead.py, loaded and not.
"""
from __future__ import annotations

import ctypes
import mmap
import os
import pickle
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.core import errors
from cosim.fmi import archive
from cosim.core.component import Buffer, Component, Fetch, Flush
from cosim.core.errors import ComponentError, ConfigError
from cosim.core.variables import TYPES, Variable

DEFAULT_TIMEOUT = 10.0      # seconds any one call into the worker may take
STARTUP_TIMEOUT = 60.0      # starting the interpreter and loading the FMU
SPIN_SECONDS = 2e-4         # how long an idle shm worker spins before it blocks on the pipe
MASTER_SPIN_SECONDS = 5e-5  # how long the shm master spins for a reply before it blocks on the pipe
CHANNELS = ("shm", "pipe")
DEFAULT_CHANNEL = os.environ.get("COSIM_ISOLATION_CHANNEL", "shm")

OP_STEP, OP_FETCH = 1, 2
_MSG_STEP, _MSG_FETCH, _MSG_WAKE, _MSG_DONE = b"S", b"F", b"W", b"D"


class _Header(ctypes.Structure):
    """The first bytes of the mapped file: the shm command protocol and the arguments of a step."""

    _fields_ = [("seq", ctypes.c_int64), ("reply", ctypes.c_int64), ("op", ctypes.c_int64),
                ("status", ctypes.c_int64), ("dirty", ctypes.c_int64), ("sleeping", ctypes.c_int64),
                ("waiting", ctypes.c_int64), ("t", ctypes.c_double), ("h", ctypes.c_double)]


HEADER_BYTES = 128
assert ctypes.sizeof(_Header) <= HEADER_BYTES


_yield = getattr(os, "sched_yield", lambda: None)   # gives the CPU away while spinning
CREDIT_MAX = 32             # hits that make spinning the settled choice
MISS_COST = 16              # credit a miss takes away: spin only while at least 16 in 17 spins hit (a miss can cost a time slice)
PROBE_EVERY = 32            # while blocking, try one spin after this many waits (doubling up to x1024)


class _SpinPolicy:
    """Whether the next wait spins: only while spinning pays (adaptive spinning).

    A spin "hits" when the awaited event comes within its bounded period, and "misses" when it
    ends without it or sees it only later (the other process is descheduled or still busy, or a
    yield gave the core to another process for a whole time slice). A hit adds one credit (up to
    CREDIT_MAX), a miss takes MISS_COST; without credit the waits block right away, so on a busy
    machine a waiting process gives its core to the one it waits for instead of competing with it.
    While blocking, one wait in PROBE_EVERY spins again (a hit earns the credit back); each fall
    back into blocking doubles that interval, and spinning that settles (CREDIT_MAX) resets it.
    COSIM_ISOLATION_SPIN=fixed always spins (for benchmarks).
    """

    __slots__ = ("period", "credit", "countdown", "interval", "fixed")

    def __init__(self, period: float) -> None:
        self.period = period
        self.credit, self.countdown, self.interval = CREDIT_MAX, 0, PROBE_EVERY
        self.fixed = os.environ.get("COSIM_ISOLATION_SPIN") == "fixed"

    def spin_for(self) -> float:
        """Seconds the next wait may spin (0: block at once)."""
        if self.credit > 0 or self.fixed:
            return self.period
        self.countdown -= 1
        if self.countdown > 0:
            return 0.0
        self.countdown = self.interval
        return self.period

    def hit(self) -> None:
        self.credit = min(max(self.credit, 0) + 1, CREDIT_MAX)
        if self.credit == CREDIT_MAX:
            self.interval = PROBE_EVERY

    def missed(self) -> None:
        if self.credit > 0:
            self.credit -= MISS_COST
        if self.credit <= 0:   # into blocking, or a probe that failed
            self.countdown = self.interval
            self.interval = min(self.interval * 2, PROBE_EVERY * 1024)


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            sig = signal.Signals(-code)
            return f"was killed by {sig.name} ({signal.strsignal(sig) or 'signal'})"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code} (the FMU called exit() or the worker failed)"


class IsolatedFMUComponent(Component):
    """An FMU run in a separate worker process, behind the ordinary Component contract.

    Parameters as for FMUComponent, plus the per-call ``timeout`` in seconds and the ``channel``.
    The model description is read in the master (variables, capabilities, validation); the binary is
    only ever loaded in the worker.
    """

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, timeout: float = DEFAULT_TIMEOUT, channel: str | None = None) -> None:
        from cosim.fmi.cosimulation import FMUComponent

        channel = channel or DEFAULT_CHANNEL
        if channel not in CHANNELS:
            raise ConfigError(f"component {name!r}: isolation channel {channel!r} is not one of {', '.join(CHANNELS)}")
        if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and timeout > 0):
            raise ConfigError(f"component {name!r}: timeout must be a positive number of seconds, not {timeout!r}")
        self.name = name
        self.path = Path(path)
        self.timeout = float(timeout)
        self.channel = channel
        self._meta = FMUComponent(name, path, validate=validate)
        meta = self._meta
        self.model_description = meta.model_description
        self.fmi_version, self.is_fmi3 = meta.fmi_version, meta.is_fmi3
        self.capabilities = meta.capabilities
        self._proc: subprocess.Popen | None = None
        self._conn: Any = None
        self._folder: str | None = None
        self._mm: mmap.mmap | None = None
        self._hdr: _Header | None = None
        self._next = HEADER_BYTES
        self._capacity = 0
        self._regions = 0
        self._seq = 0
        self._policy = _SpinPolicy(MASTER_SPIN_SECONDS)
        self._dirty = 0          # bit i: region i was flushed since the last command
        self._stale = True       # reader regions do not reflect the worker's current values
        self._dead: str | None = None
        self._warnings: str | None = None
        if parameters:
            self.set(parameters)

    @property
    def variables(self) -> dict[str, Variable]:
        return self._meta.variables

    # worker process ----------------------------------------------------------------------------
    def instantiate(self) -> None:
        """Start the worker, load the FMU there and instantiate it (again after a free, with a new worker)."""
        self._dead, self._warnings = None, None
        self._next, self._regions, self._seq, self._dirty, self._stale = HEADER_BYTES, 0, 0, 0, True
        self._folder = archive.temp_folder(f"cosim-iso-{self.name}-")
        try:
            self._start_worker()
            pending, self._meta._pending = self._meta._pending, {}
            self._call("construct", str(self.path), pending, timeout=STARTUP_TIMEOUT, what="loading the FMU")
            self._call("instantiate", timeout=max(self.timeout, STARTUP_TIMEOUT))
        except BaseException:
            self.free()
            raise

    def _start_worker(self) -> None:
        n_numeric = sum(1 for v in self.variables.values() if v.info.numeric)
        self._capacity = HEADER_BYTES + 8 * (8 * n_numeric + 256)
        channel_file = Path(self._folder, "channel.bin")
        channel_file.write_bytes(b"\0" * self._capacity)
        with open(channel_file, "r+b") as f:
            self._mm = mmap.mmap(f.fileno(), self._capacity)
        self._hdr = _Header.from_buffer(self._mm)
        to_worker_r, to_worker_w = os.pipe()
        to_master_r, to_master_w = os.pipe()
        env = dict(os.environ, TMPDIR=self._folder, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        code = "from cosim.fmi.isolation.proxy import _worker_main; _worker_main()"
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", code, str(to_worker_r), str(to_master_w), str(channel_file), self.channel,
                 self.name],
                pass_fds=(to_worker_r, to_master_w), env=env, stdin=subprocess.DEVNULL, close_fds=True)
        except BaseException:
            os.close(to_master_r)
            os.close(to_worker_w)
            raise
        finally:
            os.close(to_worker_r)
            os.close(to_master_w)
        from multiprocessing.connection import Connection

        self._conn = _Duplex(Connection(to_master_r, writable=False), Connection(to_worker_w, readable=False))

    def _died(self, what: str) -> ComponentError:
        """The error for a worker that stopped answering: its exit status, or the timeout."""
        proc = self._proc
        code = None
        if proc is not None:
            try:
                code = proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                code = None
        if code is None:
            self._dead = f"stopped answering during {what}"
        else:
            self._dead = f"{_describe_exit(code)} during {what}"
        return ComponentError(f"component {self.name!r} (FMU {str(self.path)!r}, isolated): its worker process "
                              f"{self._dead}", component=self.name)

    def _timed_out(self, what: str, timeout: float) -> ComponentError:
        self._kill()
        self._dead = f"did not finish {what} within {timeout:g} s (timeout) and was stopped"
        return ComponentError(f"component {self.name!r}: {what} did not return within {timeout:g} s "
                              "(per-call timeout; set 'timeout' in the component's table to allow longer); "
                              "the isolated FMU process was stopped", component=self.name)

    def _kill(self) -> None:
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.kill()
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass

    def _check_alive(self, what: str) -> None:
        if self._dead is not None:
            raise ComponentError(f"component {self.name!r}: the isolated FMU process {self._dead}; "
                                 f"cannot run {what}", component=self.name)
        if self._proc is None:
            raise ComponentError(f"component {self.name!r} is not instantiated", component=self.name)

    def _receive(self, what: str, timeout: float) -> bytes:
        conn = self._conn
        deadline = time.monotonic() + timeout
        try:
            while True:
                if not conn.poll(max(0.0, deadline - time.monotonic())):
                    raise self._timed_out(what, timeout)
                message = conn.recv_bytes()
                if message != _MSG_DONE:     # a late wake-up of the shm channel
                    return message
        except (EOFError, OSError):
            raise self._died(what) from None

    def _call(self, method: str, *args: Any, timeout: float | None = None, what: str | None = None) -> Any:
        """Run a method of the hosted component in the worker (the slow path: pickled messages)."""
        what = what or method
        self._check_alive(what)
        try:
            self._conn.send_bytes(pickle.dumps((method, args, self._dirty)))
        except OSError:
            raise self._died(what) from None
        self._dirty = 0
        self._stale = True
        kind, payload = pickle.loads(self._receive(what, timeout or self.timeout))
        if kind == "error":
            raise self._rebuild(payload)
        return payload

    def _rebuild(self, payload: tuple) -> Exception:
        cls_name, message = payload[:2]
        cls = getattr(errors, cls_name, None)
        if isinstance(cls, type) and issubclass(cls, errors.CosimError):
            exc = cls(message)
            if isinstance(exc, (ComponentError, errors.SimulationTerminated)):
                exc.component = self.name
                exc.time = payload[2] if len(payload) > 2 else None
            return exc
        return ComponentError(f"component {self.name!r} (isolated) raised {cls_name}: {message}", component=self.name)

    def _last_error(self) -> Exception:
        return self._rebuild(self._call("_last_error"))

    # the fast path ------------------------------------------------------------------------------
    def _fast(self, op: int, what: str) -> None:
        """One step or fetch: arguments in the header, values in the mapped regions."""
        self._check_alive(what)
        hdr = self._hdr
        hdr.op, hdr.dirty = op, self._dirty
        self._dirty = 0
        period = 0.0 if self.channel == "pipe" else self._policy.spin_for()
        if not period:   # the pipe channel, or shm while spinning does not pay: a message and a blocking reply
            try:
                self._conn.send_bytes(_MSG_STEP if op == OP_STEP else _MSG_FETCH)
            except OSError:
                raise self._died(what) from None
            self._receive(what, self.timeout)
        else:
            self._seq += 1
            hdr.seq = seq = self._seq
            if hdr.sleeping:
                try:
                    self._conn.send_bytes(_MSG_WAKE)
                except OSError:
                    raise self._died(what) from None
            if hdr.reply != seq:
                self._spin(seq, what, period)
        self._stale = False
        if hdr.status:
            raise self._last_error()

    def _spin(self, seq: int, what: str, period: float) -> None:
        """Wait for the worker's reply: spin for `period`, then block on the pipe until it says done."""
        hdr, now = self._hdr, time.monotonic
        spin_until = now() + period
        n = 0
        while hdr.reply != seq:
            n += 1
            if n & 0xF == 0:
                if now() > spin_until:
                    break
                _yield()
        else:   # a reply found after the period (the CPU went elsewhere while yielding) did not pay
            self._policy.hit() if now() <= spin_until else self._policy.missed()
            return
        self._policy.missed()
        conn = self._conn
        deadline = now() + self.timeout
        hdr.waiting = 1
        try:
            while hdr.reply != seq:
                remaining = deadline - now()
                if remaining <= 0:
                    raise self._timed_out(what, self.timeout)
                try:
                    if hdr.sleeping and hdr.reply != seq:   # the worker went to sleep without seeing the command
                        conn.send_bytes(_MSG_WAKE)
                    if conn.poll(min(remaining, 0.001)):    # short slices bound a lost wake-up
                        conn.recv_bytes()
                except (EOFError, OSError):
                    raise self._died(what) from None
        finally:
            hdr.waiting = 0

    def _region(self, kind: str, names: Sequence[str], what: str) -> tuple[ctypes.Array, int]:
        """A typed array over the shared mapping (C type of the one variable type of `names`)."""
        ctype = self._ctype(names, what)
        size = -(-ctypes.sizeof(ctype) * len(names) // 8) * 8    # regions stay 8-byte aligned
        if self._next + size > self._capacity:
            raise ComponentError(f"component {self.name!r}: too many readers and writers for the isolated "
                                 "component's shared buffer", component=self.name)
        offset, self._next = self._next, self._next + size
        index = self._regions
        if index >= 63:
            raise ComponentError(f"component {self.name!r}: too many writers for an isolated component",
                                 component=self.name)
        self._regions += 1
        self._call("_region", kind, list(names), offset, index)
        return (ctype * len(names)).from_buffer(self._mm, offset), index

    def _ctype(self, names: Sequence[str], what: str) -> Any:
        """The C type of one value of `names` (None for String and Binary), checked as in process."""
        type_, _ = self._meta._typed_vrs(names, what)
        if what == "input derivatives" or self._meta._has_elements(names):
            self._meta._real_vrs(names, what)
        info = TYPES[type_]
        return (info.c3 if self.is_fmi3 else info.c2) if info.numeric else None

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        if self._ctype(names, "reading") is None:     # String, Binary: through the pipe, after each step
            names = list(names)
            buf: list = [None] * len(names)

            def fetch_objects() -> None:
                buf[:] = self.get(names)
            return buf, fetch_objects
        buf, _ = self._region("reader", names, "reading")

        def fetch() -> None:
            if self._stale:
                self._fast(OP_FETCH, "reading outputs")
        return buf, fetch

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        if self._ctype(names, "writing") is None:
            names = list(names)
            objects: list = [None] * len(names)

            def flush_objects() -> None:
                self.set(dict(zip(names, objects)))
                self._stale = True
            return objects, flush_objects
        buf, index = self._region("writer", names, "writing")
        bit = 1 << index

        def flush() -> None:
            self._dirty |= bit
            self._stale = True
        return buf, flush

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        if not self.can_interpolate_inputs or self.is_fmi3:
            return self._meta.derivative_writer(names)   # raises the in-process message
        buf, index = self._region("derivatives", names, "input derivatives")
        bit = 1 << index

        def flush() -> None:
            self._dirty |= bit
        return buf, flush

    def set_input_derivatives(self, names: Sequence[str], derivatives: Sequence[float]) -> None:
        self._call("set_input_derivatives", list(names), list(derivatives))

    def stepper(self) -> Any:
        hdr, fast = self._hdr, self._fast

        def step(t: float, h: float) -> None:
            hdr.t = t
            hdr.h = h
            fast(OP_STEP, "do_step")
        return step

    def do_step(self, t: float, h: float) -> None:
        self.stepper()(t, h)

    # lifecycle and slow path -------------------------------------------------------------------
    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._call("setup", start_time, stop_time)

    def enter_initialization(self) -> None:
        self._call("enter_initialization")

    def exit_initialization(self) -> None:
        self._call("exit_initialization")

    def terminate(self) -> None:
        if self._proc is not None and self._dead is None:
            self._call("terminate")

    def reset(self) -> None:
        """Return to the state after instantiation (fmi2Reset / fmi3Reset), in the worker.

        Readers and writers are dropped too (the next run prepares its own), so a component reused for
        many runs (cosim.studies.sweep) never runs out of room in the shared buffer.
        """
        self._call("reset")
        self._call("_drop_regions")
        self._next, self._regions, self._dirty, self._stale = HEADER_BYTES, 0, 0, True

    def get(self, names: Sequence[str]) -> list:
        if self._proc is None:
            return self._meta.get(names)
        return self._call("get", list(names))

    def set(self, values: Mapping[str, Any]) -> None:
        if self._proc is None:
            self._meta.set(values)
        else:
            self._call("set", dict(values))

    def get_state(self) -> Any:
        if not self.can_get_set_state:
            return super().get_state()
        return self._call("_get_state")

    def set_state(self, state: Any) -> None:
        if not self.can_get_set_state:
            super().set_state(state)
        self._call("_set_state", state)

    def warnings_note(self) -> str | None:
        """The hosted FMU's warning summary (kept from the worker when it is freed)."""
        if self._proc is not None and self._dead is None:
            return self._call("warnings_note")
        return self._warnings

    def log_tail(self) -> str:
        """The hosted FMU's most recent log messages."""
        if self._proc is None or self._dead is not None:
            return "(no messages)"
        return self._call("log_tail")

    def free(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            if self._dead is None and proc.poll() is None:
                self._proc = proc
                try:
                    self._warnings = self._call("warnings_note", timeout=min(self.timeout, 5.0), what="free")
                    self._call("_exit", timeout=min(self.timeout, 5.0), what="free")
                except ComponentError:
                    pass
                self._proc = None
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            self._dead = self._dead or "was freed"
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        self._hdr = None
        if self._mm is not None:
            try:
                self._mm.close()
            except BufferError:      # the master's buffers still view it; the mapping goes with them
                pass
            self._mm = None
        if self._folder is not None:
            archive.remove(self._folder)
            self._folder = None

    def __del__(self) -> None:
        try:
            self.free()
        except Exception:
            pass


class _Duplex:
    """A reading and a writing multiprocessing Connection used as one."""

    def __init__(self, rx: Any, tx: Any) -> None:
        self.rx, self.tx = rx, tx
        self.poll, self.recv_bytes, self.send_bytes = rx.poll, rx.recv_bytes, tx.send_bytes

    def close(self) -> None:
        for c in (self.rx, self.tx):
            try:
                c.close()
            except OSError:
                pass


# worker side ------------------------------------------------------------------------------------
class _Worker:
    """Runs inside the worker process: hosts the FMUComponent and answers the master's commands."""

    def __init__(self, conn: _Duplex, mm: mmap.mmap, name: str) -> None:
        self.conn, self.mm, self.name = conn, mm, name
        self.hdr = _Header.from_buffer(mm)
        self.comp: Any = None
        self.readers: list[tuple[ctypes.Array, Buffer, Fetch, int]] = []
        self.writers: list[tuple[int, ctypes.Array, Buffer, Flush, int]] = []
        self.stepper: Any = None
        self.last_error: tuple = ("ComponentError", "no error")   # class name, message[, time]
        self.states: dict[int, Any] = {}

    # commands -----------------------------------------------------------------------------------
    def construct(self, path: str, pending: dict) -> None:
        from cosim.fmi.cosimulation import FMUComponent

        self.comp = FMUComponent(self.name, path, parameters=pending, validate=False)

    def _region(self, kind: str, names: list[str], offset: int, index: int) -> None:
        if kind == "reader":
            buf, fetch = self.comp.reader(names)
        else:
            make = self.comp.writer if kind == "writer" else self.comp.derivative_writer
            buf, flush = make(names)
        nbytes = ctypes.sizeof(buf)
        shared = (ctypes.c_char * nbytes).from_buffer(self.mm, offset)
        if kind == "reader":
            self.readers.append((shared, buf, fetch, nbytes))
        else:
            self.writers.append((1 << index, shared, buf, flush, nbytes))
            self.writers.sort(key=lambda w: w[0])

    def _last_error(self) -> tuple:
        return self.last_error

    def _drop_regions(self) -> None:
        self.readers.clear()
        self.writers.clear()

    def _get_state(self) -> int:
        state = self.comp.get_state()
        key = len(self.states) + 1
        self.states[key] = state
        return key

    def _set_state(self, key: int) -> None:
        self.comp.set_state(self.states[key])

    def _exit(self) -> None:
        try:
            self.comp.free() if self.comp is not None else None
        finally:
            raise SystemExit(0)

    # dispatch ------------------------------------------------------------------------------------
    def apply(self, dirty: int) -> None:
        for bit, shared, buf, flush, nbytes in self.writers:
            if dirty & bit:
                ctypes.memmove(buf, shared, nbytes)
                flush()

    def fast(self, op: int) -> int:
        """A step or a fetch; 0 when it succeeded, 1 with the error kept for _last_error."""
        hdr = self.hdr
        try:
            if hdr.dirty:
                self.apply(hdr.dirty)
            ended = None
            if op == OP_STEP:
                if self.stepper is None:
                    self.stepper = self.comp.stepper()
                try:
                    self.stepper(hdr.t, hdr.h)
                except errors.SimulationTerminated as exc:   # a normal end: the outputs are still read
                    ended = exc
            for shared, buf, fetch, nbytes in self.readers:
                fetch()
                ctypes.memmove(shared, buf, nbytes)
            if ended is not None:
                raise ended
            return 0
        except Exception as exc:
            self.last_error = (type(exc).__name__, str(exc), getattr(exc, "time", None))
            return 1

    def slow(self, message: bytes) -> None:
        method, args, dirty = pickle.loads(message)
        try:
            if dirty:
                self.apply(dirty)
            target = getattr(self, method, None) if method.startswith("_") or method == "construct" else None
            result = (target or getattr(self.comp, method))(*args)
            reply = ("ok", result)
        except SystemExit:
            self.conn.send_bytes(pickle.dumps(("ok", None)))
            raise
        except Exception as exc:
            reply = ("error", (type(exc).__name__, str(exc)))
        if method == "instantiate":
            self.stepper = None
        self.conn.send_bytes(pickle.dumps(reply))

    def serve_pipe(self) -> None:
        conn, hdr = self.conn, self.hdr
        while True:
            message = conn.recv_bytes()
            if message == _MSG_STEP:
                hdr.status = self.fast(OP_STEP)
                conn.send_bytes(b".")
            elif message == _MSG_FETCH:
                hdr.status = self.fast(OP_FETCH)
                conn.send_bytes(b".")
            else:
                self.slow(message)

    def serve_shm(self) -> None:
        conn, hdr = self.conn, self.hdr
        last = hdr.seq
        yield_, now, policy = _yield, time.monotonic, _SpinPolicy(SPIN_SECONDS)
        while True:
            spinning, n = False, 0
            while True:
                seq = hdr.seq
                if seq != last:
                    if spinning:
                        policy.hit() if now() <= idle_until else policy.missed()
                    last = seq
                    hdr.status = self.fast(hdr.op)
                    hdr.reply = seq
                    if hdr.waiting:
                        conn.send_bytes(_MSG_DONE)
                    spinning = False
                    continue
                if not spinning:
                    period = policy.spin_for()
                    if not period:
                        break
                    spinning, idle_until = True, now() + period
                n += 1
                if n & 0x3F == 0:
                    if conn.poll(0):   # a message: the master blocks (or calls the slow path), spinning did not pay
                        policy.missed()
                        break
                    if now() > idle_until:
                        policy.missed()
                        break
                    yield_()
            hdr.sleeping = 1
            if hdr.seq != last:
                hdr.sleeping = 0
                continue
            if conn.poll(0.002):
                message = conn.recv_bytes()
                hdr.sleeping = 0
                if message == _MSG_STEP or message == _MSG_FETCH:   # the master blocks: answer over the pipe
                    hdr.status = self.fast(OP_STEP if message == _MSG_STEP else OP_FETCH)
                    conn.send_bytes(b".")
                elif message != _MSG_WAKE:
                    self.slow(message)
            else:
                hdr.sleeping = 0


def _worker_main() -> None:
    """Entry point of the worker process: argv = read fd, write fd, channel file, channel, component name."""
    from multiprocessing.connection import Connection

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    read_fd, write_fd, channel_file, channel, name = sys.argv[1:6]
    conn = _Duplex(Connection(int(read_fd), writable=False), Connection(int(write_fd), readable=False))
    with open(channel_file, "r+b") as f:
        mm = mmap.mmap(f.fileno(), 0)
    worker = _Worker(conn, mm, name)
    try:
        worker.serve_pipe() if channel == "pipe" else worker.serve_shm()
    except (EOFError, OSError, SystemExit):
        pass
    finally:
        if worker.comp is not None:
            worker.comp.free()
        os._exit(0)
