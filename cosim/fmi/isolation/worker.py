"""Out-of-process FMUs, worker side: the process that hosts the FMUComponent and answers the master's commands.

Started by cosim.fmi.isolation.proxy as `python -c "from cosim.fmi.isolation.worker import main; main()"`
with its pipe ends, the channel file, the channel kind and the component name on the command line. Every
error goes back with this process's traceback.
"""
from __future__ import annotations

import ctypes
import mmap
import os
import pickle
import signal
import sys
import time
import traceback
from typing import Any

from cosim.core import errors
from cosim.core.interrupts import die_with_parent
from cosim.core.component import Buffer, Fetch, Flush
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.isolation.channel import (OP_FETCH, OP_STEP, SPIN_SECONDS, Duplex, Header, MSG_DONE, MSG_FETCH,
                                         MSG_STEP, MSG_WAKE, SpinPolicy, yield_cpu)


class _Worker:
    """Runs inside the worker process: hosts the FMUComponent and answers the master's commands."""

    def __init__(self, conn: Duplex, mm: mmap.mmap, name: str) -> None:
        self.conn, self.mm, self.name = conn, mm, name
        self.hdr = Header.from_buffer(mm)
        self.comp: Any = None
        self.readers: list[tuple[ctypes.Array, Buffer, Fetch, int]] = []
        self.writers: list[tuple[int, ctypes.Array, Buffer, Flush, int]] = []
        self.stepper: Any = None
        self.last_error: tuple = ("ComponentError", "no error", None, "")   # _error_payload
        self.states: dict[int, Any] = {}

    # commands -----------------------------------------------------------------------------------
    def construct(self, path: str, pending: dict, solver: dict | None = None) -> None:
        """The hosted component: a co-simulation FMU, or (`solver` given) a model-exchange FMU and its integrator."""
        if solver is None:
            self.comp = FMUComponent(self.name, path, parameters=pending, validate=False)
        else:
            from cosim.fmi.model_exchange import MEComponent

            self.comp = MEComponent(self.name, path, parameters=pending, validate=False, **solver)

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

    def _status_error(self, function: str, status: int) -> tuple:
        return _error_payload(self.comp.status_error(function, status), trace=False)

    def _drop_regions(self) -> None:
        self.readers.clear()
        self.writers.clear()

    def _get_state(self) -> int:
        state = self.comp.get_state()
        key = max(self.states, default=0) + 1
        self.states[key] = state
        return key

    def _set_state(self, key: int) -> None:
        self.comp.set_state(self.states[key])

    def _free_state(self, key: int) -> None:
        self.comp.free_state(self.states.pop(key))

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
            self.last_error = _error_payload(exc)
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
            reply = ("error", _error_payload(exc))
        if method == "instantiate":
            self.stepper = None
        self.conn.send_bytes(pickle.dumps(reply))

    def serve_pipe(self) -> None:
        conn, hdr = self.conn, self.hdr
        while True:
            message = conn.recv_bytes()
            if message == MSG_STEP:
                hdr.status = self.fast(OP_STEP)
                conn.send_bytes(b".")
            elif message == MSG_FETCH:
                hdr.status = self.fast(OP_FETCH)
                conn.send_bytes(b".")
            else:
                self.slow(message)

    def serve_shm(self) -> None:
        conn, hdr = self.conn, self.hdr
        last = hdr.seq
        yield_, now, policy = yield_cpu, time.monotonic, SpinPolicy(SPIN_SECONDS)
        idle_until = 0.0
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
                        conn.send_bytes(MSG_DONE)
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
                if message == MSG_STEP or message == MSG_FETCH:   # the master blocks: answer over the pipe
                    hdr.status = self.fast(OP_STEP if message == MSG_STEP else OP_FETCH)
                    conn.send_bytes(b".")
                elif message != MSG_WAKE:
                    self.slow(message)
            else:
                hdr.sleeping = 0


def main() -> None:
    """Entry point of the worker process: argv = read fd, write fd, channel file, channel, component name."""
    from multiprocessing.connection import Connection

    # the master takes Ctrl-C, a closed terminal and SIGTERM sent to the whole group, and stops this process; it
    # also ends when the master's pipe closes, or (Linux) when the master dies while the FMU hangs in C
    for name in ("SIGINT", "SIGHUP", "SIGTERM"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    if os.environ.get("COSIM_MAIN_THREAD_PARENT") == "1":
        die_with_parent()
    read_fd, write_fd, channel_file, channel, name = sys.argv[1:6]
    conn = Duplex(Connection(int(read_fd), writable=False), Connection(int(write_fd), readable=False))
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


def _error_payload(exc: BaseException, trace: bool = True) -> tuple:
    """What the master needs to raise the error again: class name, message, time (a termination's) and this
    process's traceback (of the exception being handled; none for an error made, not raised)."""
    return (type(exc).__name__, str(exc), getattr(exc, "time", None), traceback.format_exc() if trace else "")
