"""The isolation channel: the pipe and the shared mapping between the master and an FMU worker process.

Numbers never travel through the pipe: every reader, writer and derivative writer is a
region of typed C values (the FMU's own C type) in a file mapped by both processes (``channel.bin``
in the component's temporary folder), and the master's buffers are ctypes arrays over that mapping,
so the compiled step writes inputs and reads outputs exactly as it does in process (String and
Binary values, which are not C numbers, go through the pipe). A step is then a command plus an
acknowledgement. Two ways to signal it are implemented (``channel = "pipe" | "shm"``):

* ``pipe``: a one-byte message over a pipe and a one-byte reply; both processes block in the kernel.
* ``shm``: sequence counters in the mapped header; each side spins on them only while spinning pays
  (SpinPolicy: a spin that does not see the other side within its bounded period, MASTER_SPIN_SECONDS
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
import os
import signal
from typing import Any

DEFAULT_TIMEOUT = 10.0      # seconds any one call into the worker may take
STARTUP_TIMEOUT = 60.0      # starting the interpreter and loading the FMU
SPIN_SECONDS = 2e-4         # how long an idle shm worker spins before it blocks on the pipe
MASTER_SPIN_SECONDS = 5e-5  # how long the shm master spins for a reply before it blocks on the pipe
CHANNELS = ("shm", "pipe")
DEFAULT_CHANNEL = os.environ.get("COSIM_ISOLATION_CHANNEL", "shm")

OP_STEP, OP_FETCH = 1, 2
MSG_STEP, MSG_FETCH, MSG_WAKE, MSG_DONE = b"S", b"F", b"W", b"D"


class Header(ctypes.Structure):
    """The first bytes of the mapped file: the shm command protocol and the arguments of a step."""

    _fields_ = [("seq", ctypes.c_int64), ("reply", ctypes.c_int64), ("op", ctypes.c_int64),
                ("status", ctypes.c_int64), ("dirty", ctypes.c_int64), ("sleeping", ctypes.c_int64),
                ("waiting", ctypes.c_int64), ("t", ctypes.c_double), ("h", ctypes.c_double)]


HEADER_BYTES = 128
assert ctypes.sizeof(Header) <= HEADER_BYTES


yield_cpu = getattr(os, "sched_yield", lambda: None)   # gives the CPU away while spinning
CREDIT_MAX = 32             # hits that make spinning the settled choice
MISS_COST = 16              # credit a miss takes away: spin only while at least 16 in 17 spins hit (a miss can cost a time slice)
PROBE_EVERY = 32            # while blocking, try one spin after this many waits (doubling up to x1024)


class SpinPolicy:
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


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            sig = signal.Signals(-code)
            return f"was killed by {sig.name} ({signal.strsignal(sig) or 'signal'})"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code} (the FMU called exit() or the worker failed)"


class Duplex:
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
