"""Out-of-process FMUs, master side: a Component whose FMUComponent lives in a worker process.

A segfault, abort(), exit() or endless loop inside the FMU then kills or stalls only the worker; the
master sees the dead process (exit code or signal name) or a per-call timeout, and raises a
ComponentError naming the component, so the execution frees everything and keeps the CSV rows.
The worker is a fresh interpreter (subprocess, POSIX ``pass_fds`` for its pipe ends), never a fork
of the master, and its temporary files live in a folder the master removes even after a crash.

The channel (shared buffers, pipe, adaptive spinning) is cosim.fmi.isolation.channel; the worker's side is
cosim.fmi.isolation.worker. An error raised in the worker arrives with the worker's traceback as a note
(shown by `cosim --debug`).
"""
# long module: one class, the master side of the worker protocol (start, call, fast step, reader/writer
# regions, death and timeout diagnosis, free); split, one lifecycle would be spread over several files
from __future__ import annotations

import ctypes
import mmap
import os
import pickle
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.core import errors
from cosim.core.component import Buffer, Component, Fetch, Flush
from cosim.core.errors import ComponentError, ConfigError, CosimError
from cosim.core.variables import TYPES, Variable
from cosim.fmi import archive, call_log
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.event_mode import WithoutEventMode
from cosim.fmi.isolation.channel import (CHANNELS, CREDIT_MAX, DEFAULT_CHANNEL, DEFAULT_TIMEOUT,  # noqa: F401
                                         HEADER_BYTES, MASTER_SPIN_SECONDS, MISS_COST, OP_FETCH, OP_STEP,
                                         PROBE_EVERY, STARTUP_TIMEOUT, describe_exit, Duplex, Header,
                                         MSG_DONE, MSG_FETCH, MSG_STEP, MSG_WAKE, SpinPolicy, yield_cpu)


class IsolatedFMUComponent(WithoutEventMode, Component):
    """An FMU run in a separate worker process, behind the ordinary Component contract.

    Parameters as for FMUComponent, plus the per-call ``timeout`` in seconds and the ``channel``.
    The model description is read in the master (variables, capabilities, validation); the binary is
    only ever loaded in the worker.
    """

    interface = "co-simulation"

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, timeout: float = DEFAULT_TIMEOUT, channel: str | None = None) -> None:
        channel = channel or DEFAULT_CHANNEL
        if channel not in CHANNELS:
            raise ConfigError(f"component {name!r}: isolation channel {channel!r} is not one of {', '.join(CHANNELS)}")
        if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and timeout > 0):
            raise ConfigError(f"component {name!r}: timeout must be a positive number of seconds, not {timeout!r}")
        self.name = name
        self.path = Path(path)
        self.timeout = float(timeout)
        self.channel = channel
        self._meta = self._metadata(validate)
        meta = self._meta
        self.model_description = meta.model_description
        self.fmi_version, self.is_fmi3 = meta.fmi_version, meta.is_fmi3
        self.capabilities = meta.capabilities
        self._proc: subprocess.Popen | None = None
        self._conn: Any = None
        self._folder: str | None = None
        self._mm: mmap.mmap | None = None
        self._hdr: Header | None = None
        self._next = HEADER_BYTES
        self._capacity = 0
        self._regions = 0
        self._seq = 0
        self._policy = SpinPolicy(MASTER_SPIN_SECONDS)
        self._dirty = 0          # bit i: region i was flushed since the last command
        self._stale = True       # reader regions do not reflect the worker's current values
        self._dead: str | None = None
        self._warnings: str | None = None
        if parameters:
            self.set(parameters)

    _solver: dict[str, Any] | None = None   # model exchange: the MEComponent's options (IsolatedMEComponent)

    def _metadata(self, validate: bool) -> Any:
        """The component in the master that reads the model description (its binary is never loaded here)."""
        return FMUComponent(self.name, self.path, validate=validate)

    @property
    def variables(self) -> dict[str, Variable]:
        return self._meta.variables

    # worker process ----------------------------------------------------------------------------
    def instantiate(self) -> None:
        """Start the worker, load the FMU there and instantiate it (again after a free, with a new worker)."""
        if call_log.active() is not None:
            raise ConfigError(f"component {self.name!r}: the FMI call log records the calls of FMUs in this process; "
                              "this one is isolated in its own (isolate = true, --isolate-all): run it without "
                              "isolation to log its calls")
        self._dead, self._warnings = None, None
        self._next, self._regions, self._seq, self._dirty, self._stale = HEADER_BYTES, 0, 0, 0, True
        self._folder = archive.temp_folder(f"cosim-iso-{self.name}-")
        try:
            self._start_worker()
            pending, self._meta._pending = self._meta._pending, {}
            self._call("construct", str(self.path), pending, self._solver, timeout=STARTUP_TIMEOUT,
                       what="loading the FMU")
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
        self._hdr = Header.from_buffer(self._mm)
        to_worker_r, to_worker_w = os.pipe()
        to_master_r, to_master_w = os.pipe()
        env = dict(os.environ, TMPDIR=self._folder, PYTHONPATH=os.pathsep.join(p for p in sys.path if p),
                   COSIM_MAIN_THREAD_PARENT=str(int(threading.current_thread() is threading.main_thread())))
        code = "from cosim.fmi.isolation.worker import main; main()"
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

        self._conn = Duplex(Connection(to_master_r, writable=False), Connection(to_worker_w, readable=False))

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
            self._dead = f"{describe_exit(code)} during {what}"
        return ComponentError(f"component {self.name!r} (FMU {str(self.path)!r}, isolated): its worker process "
                              f"{self._dead}", component=self.name)

    def _timed_out(self, what: str, timeout: float) -> ComponentError:
        self._kill()
        self._dead = f"did not finish {what} within {timeout:g} s (timeout) and was stopped"
        return ComponentError(f"component {self.name!r}: {what} did not return within {timeout:g} s "
                              "(per-call timeout; set 'timeout' in the component's table to allow longer); "
                              "the isolated FMU process was stopped", component=self.name)

    def _interrupted(self, what: str) -> None:
        """Ctrl-C (or SIGTERM, the time limit) between a command and its reply: the channel is out of step, so the
        worker is stopped instead of being asked anything more (free() then only removes its folder)."""
        self._kill()
        self._dead = f"was stopped: the run was interrupted during {what}"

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
                if message != MSG_DONE:     # a late wake-up of the shm channel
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
        try:
            kind, payload = pickle.loads(self._receive(what, timeout or self.timeout))
        except KeyboardInterrupt:
            self._interrupted(what)
            raise
        if kind == "error":
            raise self._rebuild(payload)
        return payload

    def _rebuild(self, payload: tuple) -> Exception:
        """The worker's error (class name, message, time, traceback) as an exception of the master; the
        worker's traceback goes along as a note, which a traceback print (cosim --debug) shows."""
        cls_name, message, time_, trace = payload
        cls = getattr(errors, cls_name, None)
        if isinstance(cls, type) and issubclass(cls, errors.CosimError):
            exc = cls(message)
            if isinstance(exc, (ComponentError, errors.SimulationTerminated)):
                exc.component = self.name
                exc.time = time_
        else:
            exc = ComponentError(f"component {self.name!r} (isolated) raised {cls_name}: {message}",
                                 component=self.name)
        if trace:
            exc.add_note(f"in the worker process of component {self.name!r}:\n{trace.rstrip()}")
        return exc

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
        try:
            if not period:   # the pipe channel, or shm while spinning does not pay: a message and a blocking reply
                try:
                    self._conn.send_bytes(MSG_STEP if op == OP_STEP else MSG_FETCH)
                except OSError:
                    raise self._died(what) from None
                self._receive(what, self.timeout)
            else:
                self._seq += 1
                hdr.seq = seq = self._seq
                if hdr.sleeping:
                    try:
                        self._conn.send_bytes(MSG_WAKE)
                    except OSError:
                        raise self._died(what) from None
                if hdr.reply != seq:
                    self._spin(seq, what, period)
        except KeyboardInterrupt:
            self._interrupted(what)
            raise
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
                yield_cpu()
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
                        conn.send_bytes(MSG_WAKE)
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
            self._meta.real_vrs(names, what)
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

    @property
    def can_reset(self) -> bool:
        return True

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

    def free_state(self, state: Any) -> None:
        if self.can_get_set_state and self._proc is not None and self._dead is None:
            self._call("_free_state", state)

    def native_step(self) -> None:
        """None: the FMU steps in the worker, through the channel (stepper)."""
        return None

    def inner_names(self) -> Mapping[str, str]:
        return self._meta.inner_names()

    def input_files(self) -> list:
        return self._meta.input_files()

    integration_note = None   # a co-simulation FMU: no integrator of the master's

    def limit_tolerance(self, tolerance: float) -> bool:
        return False

    def record_events(self, names: Sequence[str] | None) -> None:
        """[output] events: the worker's component keeps the values at its events (MEComponent.record_events)."""
        self._call("record_events", None if names is None else list(names))

    def take_event_rows(self) -> list[list]:
        """The worker's event rows since the last call (a round trip per step, only with [output] events)."""
        return self._call("take_event_rows")

    def status_error(self, function: str, status: int) -> CosimError:
        """The hosted FMU's own error for `status` (a request to end the run, its log), made in the worker."""
        if self._proc is None or self._dead is not None:
            return super().status_error(function, status)
        return self._rebuild(self._call("_status_error", function, status))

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


class IsolatedMEComponent(IsolatedFMUComponent):
    """A model-exchange FMU with its integrator (cosim.fmi.model_exchange.MEComponent) in a worker process: the
    worker integrates exactly as the master would in process; `solver` as in a scenario's solver table."""

    interface = "model-exchange"

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, timeout: float = DEFAULT_TIMEOUT, channel: str | None = None,
                 solver: Mapping[str, Any] | None = None) -> None:
        from cosim.fmi.opening import me_options

        self._solver = me_options(name, solver)
        super().__init__(name, path, parameters, validate, timeout, channel)

    def _metadata(self, validate: bool) -> Any:
        from cosim.fmi.model_exchange import MEComponent

        return MEComponent(self.name, self.path, validate=validate, **self._solver)   # the options checked here

    @property
    def integration_note(self) -> str:
        return self._meta.integration_note + "; in its own worker process (isolate = true)"

    def limit_tolerance(self, tolerance: float) -> bool:
        """Step control: the integrator in the worker runs tighter (and the note here says so)."""
        self._meta.limit_tolerance(tolerance)
        if self._proc is not None:
            self._call("limit_tolerance", tolerance)
        return True

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        """Linear inputs, FMI 2.0 and 3.0: the wrapper in the worker interpolates them."""
        buf, index = self._region("derivatives", names, "input derivatives")
        bit = 1 << index

        def flush() -> None:
            self._dirty |= bit
        return buf, flush
