"""Where a sweep's runs go: this process, a pool of local worker processes (kept between sweeps, crash and
time-limit recovery), or a Dask cluster. Each backend yields one result row per run."""
from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, CosimError
from cosim.studies.worker import RunTask, run_case


class WorkerStartError(CosimError):
    """The local worker processes of a sweep die before they can take a run."""


_POOLS: dict[int, Any] = {}
_NO_MAIN_GUARD = ("the sweep's worker processes could not start: each one died before taking a run (its error is "
                  "printed above). From a Python script, keep the script's top-level code under "
                  "`if __name__ == \"__main__\":` (workers are started with spawn, which imports the script again "
                  "in each one)")
POLL = 0.25        # s between checks of the runs in progress, when runs have a time limit


def shutdown_workers() -> None:
    """Stop the local worker processes kept between sweeps (they also stop when this process exits)."""
    import shutil

    for pool, markers in _POOLS.values():
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(markers, ignore_errors=True)
    _POOLS.clear()


def _remove_markers() -> None:
    """At exit: the marker folders of the pools still open (their processes stop with this one)."""
    import shutil

    for _, markers in _POOLS.values():
        shutil.rmtree(markers, ignore_errors=True)


def _pool(workers: int) -> tuple[Any, str]:
    """A pool of `workers` local processes and the folder where its workers announce that they started
    (ready-PID) and the run in progress (PID, holding the run id)."""
    import atexit
    import multiprocessing
    import shutil
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    from cosim.studies.worker import init_pool_worker

    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # this process is a worker still importing the main script (spawn), which started a sweep itself
        raise WorkerStartError(_NO_MAIN_GUARD)
    found = _POOLS.get(workers)
    if found is None or getattr(found[0], "_broken", False):
        if found is not None:
            found[0].shutdown(wait=False)
            shutil.rmtree(found[1], ignore_errors=True)
        if not _POOLS:
            atexit.unregister(_remove_markers)
            atexit.register(_remove_markers)
        markers = tempfile.mkdtemp(prefix="cosim-sweep-")
        # spawn: a fresh interpreter per worker, no native state inherited from this process
        main = threading.current_thread() is threading.main_thread()
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=init_pool_worker, initargs=(markers, os.getpid(), main))
        found = _POOLS[workers] = (pool, markers)
    return found


def _lost(task: RunTask, status: str, error: str) -> dict[str, Any]:
    return {"case": task.case, "run_id": task.run_id, "status": status, "metrics": {}, "worker": "",
            "csv": None, "wall_time": math.nan, "error": error}


def _crashed(task: RunTask, exc: BaseException) -> dict[str, Any]:
    return _lost(task, "failed", f"the worker process died during this run, without a Python error (a crash in "
                                 f"native code such as an FMU is the usual cause; {type(exc).__name__}: {exc})")


def _in_progress(markers: str) -> dict[str, tuple[int, float]]:
    """{run id: (worker pid, seconds since the run started)} of the runs in the pool's workers now."""
    now = time.time()
    out = {}
    for p in Path(markers).iterdir():
        if p.name.isdigit():
            try:
                out[p.read_text()] = (int(p.name), now - p.stat().st_mtime)
            except OSError:
                pass        # the run ended meanwhile
    return out


def _grace(limit: float) -> float:
    """Time past a run's limit before its worker is killed: the worker's own alarm stops Python code at the
    limit (and reports the time reached); killing is for code that never returns to Python (a native hang)."""
    return max(2.0, 0.25 * limit)


def local_runs(tasks: list[RunTask], workers: int, retry: bool = True) -> Iterator[dict[str, Any]]:
    """Runs on a pool of local processes. A worker crash breaks the whole pool: the runs that were in a
    worker at that moment (announced in the pool's marker folder) are retried alone (retry=False: failed),
    and failed if they crash alone; the runs only queued go to a fresh pool. A run past its time limit (plus a
    grace) has its worker killed and is recorded as 'timeout'. Workers that die before taking a run raise
    WorkerStartError."""
    limits = {t.run_id: t.timeout for t in tasks if t.timeout is not None}
    pending = list(tasks)
    killed: dict[str, float] = {}     # run id -> its age when its worker was killed
    fruitless = 0
    while pending:
        pool, markers = _pool(workers)
        broken, finished = yield from _collect(pool, markers, pending, limits, killed)
        if not broken:
            break
        suspects, pending, stopped = yield from _triage(broken, markers, limits, killed)
        fruitless = 0 if finished or suspects or stopped else fruitless + 1
        if fruitless >= 2:
            raise WorkerStartError("the sweep's worker pool broke twice without finishing a run or showing "
                                   "which run broke it; stopping instead of starting workers again")
        yield from _retry_alone(suspects, limits, retry)


def _collect(pool: Any, markers: str, tasks: list[RunTask], limits: dict[str, float], killed: dict[str, float]):
    """Submit the tasks and yield their rows as they finish, killing the workers of runs past their limit;
    return (the tasks of a broken pool, how many finished)."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    futures = {pool.submit(run_case, t): t for t in tasks}
    broken: list[RunTask] = []
    finished = 0
    waiting = set(futures)
    try:
        while waiting:
            done, waiting = wait(waiting, timeout=POLL if limits else None, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: futures[f].case):
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    broken.append(futures[fut])
                else:
                    finished += 1
                    yield row
            if limits and waiting:
                _stop_overdue(markers, limits, killed)
    finally:
        for fut in futures:
            fut.cancel()
    return broken, finished


def _stop_overdue(markers: str, limits: dict[str, float], killed: dict[str, float]) -> None:
    for run_id, (pid, age) in _in_progress(markers).items():
        limit = limits.get(run_id)
        if limit is not None and age > limit + _grace(limit) and run_id not in killed:
            killed[run_id] = age
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _triage(broken: list[RunTask], markers: str, limits: dict[str, float], killed: dict[str, float]):
    """After a broken pool: yield a 'timeout' row for each run whose worker was killed; return (the runs that were
    in a worker when it broke, the runs only queued, whether any run was stopped)."""
    if not any(p.name.startswith("ready-") for p in Path(markers).iterdir()):
        raise WorkerStartError(_NO_MAIN_GUARD)
    running = _in_progress(markers)
    stopped = sorted((t for t in broken if t.run_id in killed), key=lambda t: t.case)
    for task in stopped:
        limit = limits[task.run_id]
        yield _lost(task, "timeout", f"the run did not return within its time limit of {limit:g} s "
                                     f"(wall clock): its worker process was stopped after "
                                     f"{killed[task.run_id]:.1f} s and replaced (time reached unknown)")
    broken = [t for t in broken if t.run_id not in killed]
    suspects = sorted((t for t in broken if t.run_id in running), key=lambda t: t.case)
    pending = sorted((t for t in broken if t.run_id not in running), key=lambda t: t.case)
    return suspects, pending, bool(stopped)


def _retry_alone(suspects: list[RunTask], limits: dict[str, float], retry: bool) -> Iterator[dict[str, Any]]:
    """Each run that was in a worker when the pool broke, once more on a pool of its own (or failed)."""
    from concurrent.futures.process import BrokenProcessPool

    for task in suspects:
        if not retry:
            yield _crashed(task, BrokenProcessPool("the run crashed its worker again, alone"))
        elif task.run_id in limits:
            yield from local_runs([task], 1, retry=False)
        else:
            yield from _alone(task)


def _alone(task: RunTask) -> Iterator[dict[str, Any]]:
    from concurrent.futures.process import BrokenProcessPool

    single, _ = _pool(1)
    try:
        yield single.submit(run_case, task).result()
    except BrokenProcessPool as exc:
        yield _crashed(task, exc)


def _scheduler_address(scheduler: str) -> str:
    return scheduler if "://" in scheduler else f"tcp://{scheduler}"


def dask_client(scheduler: Any) -> tuple[Any, bool]:
    """(client, owned): a connected client, or a one-line ConfigError when the scheduler cannot be reached."""
    import socket
    from urllib.parse import urlsplit

    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs Dask distributed: pip install 'dask[distributed]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if isinstance(scheduler, str):
        address = _scheduler_address(scheduler)
        parts = urlsplit(address)
        try:
            port = parts.port
        except ValueError:
            port = None
        if parts.scheme == "tcp":
            if not parts.hostname or port is None:
                raise ConfigError(f"--scheduler {scheduler!r}: give the Dask scheduler as tcp://HOST:PORT")
            try:
                socket.create_connection((parts.hostname, port), timeout=5.0).close()
            except OSError as exc:
                raise ConfigError(f"--scheduler {scheduler!r}: the Dask scheduler is unreachable "
                                  f"({exc.strerror or exc}); start one (`dask scheduler`) or check the address"
                                  ) from None
        scheduler = address
    try:
        return Client(scheduler, timeout=10), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--scheduler {scheduler!r}: cannot connect to the Dask scheduler "
                          f"({type(exc).__name__}: {exc})") from None


def dask_runs(tasks: list[RunTask], client: Any) -> Iterator[dict[str, Any]]:
    from distributed import as_completed

    futures = {}
    try:
        for t in tasks:
            futures[client.submit(run_case, t, key=f"cosim-run-{t.case}-{t.run_id}", pure=False)] = t
        for fut in as_completed(list(futures)):
            try:
                yield fut.result()
            except Exception as exc:
                yield _crashed(futures[fut], exc)
    finally:
        for fut in futures:
            fut.cancel()


def serial_runs(tasks: list[RunTask]) -> Iterator[dict[str, Any]]:
    for t in tasks:
        yield run_case(t)
