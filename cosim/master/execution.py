"""An execution: the lifecycle of every component, the stepping loop, observers and manipulators.

Three phases, which Execution.execute() runs in a row and Simulation (simulation.py) drives one by one:
initialize() (instantiate ... exit_initialization, the step plan, the events due at the start, the
observers' start), run_steps(k_end) (base steps up to k_end, in chunks with no manipulator due) and
finish() (terminate, the observers' finish, free; also after a failure). Whatever happens, every
component is terminated or freed, the recorder writes every row computed before a failure, and the
failure names the component, the time and the cause.
"""
from __future__ import annotations

import sys
import threading
import time as _time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core import interrupts
from cosim.core.errors import ComponentError, CosimError, SimulationTerminated, locate
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.master.algorithm import FixedStepAlgorithm
from cosim.master.compiled_step import call_in_progress
from cosim.master.manipulators import Event, Manipulator, ScheduledChanges
from cosim.master.native import native_run
from cosim.master.observers import Observer, overrides
from cosim.master.real_time import RealTimePacer
from cosim.master.recorder import Recorder
from cosim.master.step_control import VariableStepLoop
from cosim.master.timeout import RunTimeout, WallClockLimit

__all__ = ["Execution", "Experiment", "RunResult", "RunTimeout"]


@dataclass
class RunResult:
    """What a finished (or failed) run leaves: rows recorded, wall time, notes for the user."""

    rows: int = 0
    wall_time: float = 0.0
    loop_time: float = 0.0   # the stepping loop alone, without loading and initialisation
    steps: int = 0
    notes: list[str] = field(default_factory=list)
    csv: Path | None = None
    terminated: tuple[str, float] | None = None   # (component, time) when a component ended the run early


class Execution:
    """Runs a system over an experiment with a recorder, extra observers, manipulators and timed changes.

    `debug`: run the interpreted step (step.py) instead of the compiled one; the results are the same."""

    def __init__(self, system: System, experiment: Experiment, record: Sequence[str] | None = None,
                 csv: str | Path | None = None, every: int = 1, events: Sequence[Event] = (),
                 observers: Sequence[Observer] = (), progress: bool = False, keep: bool = True,
                 precision: int = 12, chunk_rows: int = 1000, reuse: bool = False, *,
                 manipulators: Sequence[Manipulator] = (), debug: bool = False) -> None:
        """`reuse`: the caller has instantiated the components and keeps them for further runs (cosim.studies.sweep
        resets and reruns them): this execution neither instantiates nor frees them."""
        experiment.check()
        self.system = system
        self.experiment = experiment
        signals = system.expand(record) if record else system.all_outputs()
        self.recorder = Recorder(signals, csv=csv, every=every, keep=keep, precision=precision,
                                 chunk_rows=chunk_rows)
        self.observers: list[Observer] = [self.recorder, *observers]
        if experiment.real_time is not None:
            self.observers.append(RealTimePacer(experiment.real_time))
        self.changes = ScheduledChanges(list(events))
        self.changes.check(system, experiment.start, experiment.step, experiment.n_steps)
        self.manipulators: list[Manipulator] = [self.changes, *manipulators]
        self.algorithm = FixedStepAlgorithm(system, experiment, observed=signals)
        self.progress = progress
        self.reuse = reuse
        self.debug = debug
        self.native = experiment.native     # the native kernel where it can run (never with debug)
        self._native: Any = None
        self.timeout: float | None = None   # wall-clock limit of execute(), s (RunTimeout past it)
        self.timeout_since: float | None = None   # the perf_counter() time it counts from (default: initialize())
        self.result = RunResult(csv=Path(csv) if csv is not None else None)
        self.k = 0                           # the next base step to take
        self.variable_steps: VariableStepLoop | None = None   # [experiment.step_control]: the loop that runs instead
        self._members: list[Any] = []
        self._instantiated: list[Any] = []
        self._started: list[Any] = []
        self._limit = WallClockLimit(None)
        self._wall0 = 0.0
        self._unhook: Any = _nothing_at_all

    @property
    def ended(self) -> bool:
        """A component asked to end the run (the last row is recorded)."""
        return bool(self.algorithm.terminations)

    def run(self):
        """Run to the stop time and return the recorded signals as a pandas DataFrame."""
        self.execute()
        return self.recorder.dataframe()

    def validate(self) -> RunResult:
        """Everything a run does before its first step (instantiate, set parameters and start values,
        initialise, prepare readers, writers and the step, apply the events due at the start, start the
        observers), then terminate and free: no step is taken and nothing is written. A run whose
        validate() passed does not fail for a configuration reason."""
        return self.execute(steps=False)

    def execute(self, steps: bool = True) -> RunResult:
        """Initialise, run every step, finish. In the main thread, SIGTERM and SIGHUP end the run as Ctrl-C does
        (cosim.core.interrupts): rows kept, components freed, then Interrupted (a KeyboardInterrupt) is raised."""
        ok = False
        with interrupts.handled():
            try:
                self.initialize()
                if steps:
                    self.run_steps(self.experiment.n_steps)
                ok = True
            finally:
                self.finish(ok)
        return self.result

    # phases ----------------------------------------------------------------------------------------
    def initialize(self) -> None:
        """Instantiate, set up and initialise every component, build the step, start manipulators and observers."""
        self._unhook = interrupts.on_emergency(self._rescue)
        with interrupts.handled():
            self._initialize()

    def _initialize(self) -> None:
        exp, alg = self.experiment, self.algorithm
        self._members = members = [self.system.component(n) for n in alg.order]
        self._wall0 = _time.perf_counter()
        self._limit = WallClockLimit(self.timeout, self.timeout_since)
        self._limit.arm()
        with self._failures():
            for comp in members:
                if not self.reuse:
                    self._instantiated.append(comp)
                    _lifecycle(comp, "instantiate")
            for comp in members:
                _lifecycle(comp, "setup", exp.start, exp.stop)
            for comp in members:
                _lifecycle(comp, "enter_initialization")
            alg.propagate()
            for name, comp in zip(alg.order, members):
                alg.feed(name)
                _lifecycle(comp, "exit_initialization")
            alg.propagate(max_iterations=1)
            alg.prepare(debug=self.debug)
            if exp.step_control is not None:
                self.variable_steps = VariableStepLoop(self)
            for m in self.manipulators:
                m.start(self)
                self._started.append(m)
                m.before_step(0)     # always: what is due at the start is set before the start values are read
            alg.refresh()
            for obs in self.observers:
                obs.start(self)
                self._started.append(obs)
            python_only = ("[experiment.step_control]" if self.variable_steps is not None else
                           "[experiment.coupling] iterate" if alg.iterated is not None else
                           "event mode" if alg.events is not None else None)
            if self.native and not self.debug and python_only:
                alg.notes.append(f"native stepping: off, {python_only} runs in the Python step")
            elif self.native and not self.debug:
                self._native = native_run(alg.step_plan, alg.failures, self.recorder, alg.notes)
                if self._native is not None:
                    self._native.check = self._limit.check
            alg.notes.extend(filter(None, (c.integration_note for c in self.system.components)))

    def run_steps(self, k_end: int) -> None:
        """Take the base steps self.k ... k_end - 1 (fewer if a component ends the run)."""
        k_end = min(k_end, self.experiment.n_steps)
        if self.ended or self.k >= k_end:
            return
        with interrupts.handled(), self._failures():
            if self.variable_steps is not None:
                exp = self.experiment
                self.variable_steps.run_until(exp.stop if k_end == exp.n_steps else exp.start + k_end * exp.step)
                self.k = k_end
                return
            self._loop(k_end)

    def finish(self, ok: bool = True) -> None:
        """Terminate (after a successful run), tell observers and manipulators, free every component."""
        try:
            if ok:
                with self._failures():
                    for comp in self._members:
                        _lifecycle(comp, "terminate")
        finally:
            self._limit.disarm()
            self._unhook()
            self._unhook = _nothing_at_all
            error = None
            for obs in self._started:
                try:
                    obs.finish()
                except Exception as exc:      # raised once everything is freed: a lost CSV is a failed run
                    error = error or exc
            self._started = []
            self.algorithm.finish()
            if self.variable_steps is not None:
                self._end_variable_steps()
            self._native = None                  # its tables point into the components' buffers
            for comp in reversed(self._instantiated):
                comp.free()
            self._instantiated = []
            self.result.wall_time = _time.perf_counter() - self._wall0
            self.result.rows = self.recorder.rows_written
            self.result.notes = list(self.algorithm.notes)
        if error is not None:
            raise error

    def _rescue(self) -> str:
        """For the watchdog, when the main thread is stuck in a call that does not return: the call, and the rows
        recorded so far written."""
        native = self._native
        frame = sys._current_frames().get(threading.main_thread().ident)
        where = native.call_in_progress() if native is not None else \
            call_in_progress(self.algorithm.step_plan, frame) or interrupts.call_in_progress()
        if native is not None:
            native.rescue_rows()
        self.recorder.finish()
        csv = self.recorder.csv
        return where + (f"; the {self.recorder.rows_written} rows computed before it are in {csv}" if csv else "")

    def _end_variable_steps(self) -> None:
        """The step-control summary note; its saved states released before the components are freed."""
        loop = self.variable_steps
        if loop.accepted:
            self.algorithm.notes.append(loop.summary())
        try:
            loop.free()
        except Exception:
            pass    # a component that failed may not release a state; freeing it releases everything

    @contextmanager
    def _failures(self) -> Iterator[None]:
        """What a failure says: the time and step it happened at."""
        exp = self.experiment
        try:
            yield
        except SimulationTerminated as exc:   # not from a step (those end the loop): during initialisation
            raise ComponentError(f"{exc} during initialisation, before the first step", component=exc.component,
                                 time=exp.start) from None
        except CosimError as exc:
            self._annotate(exc)
            raise
        except RunTimeout as exc:
            k = getattr(self, "_k", 0)
            if exc.time is None:
                locate(exc, exp.start + k * exp.step, f"step {k} of {exp.n_steps}")
            raise

    # the loop ----------------------------------------------------------------------------------------
    # long: the one stepping loop, its three forms (observers of every step, native chunks, Python chunks) side by side
    def _loop(self, k_end: int) -> None:
        n = self.experiment.n_steps
        step, record = self.algorithm.step, self.recorder.after_step
        native = self._native
        if native is not None:                # the kernel records the rows itself
            step, record = native.step, _nothing
        after = [f for o in self.observers[1:] if (f := overrides(o, "after_step"))]
        before = [f for o in self.observers if (f := overrides(o, "before_step"))]
        manipulators = self.manipulators
        ended = self.algorithm.terminations
        bar = None
        if self.progress:
            from tqdm import tqdm
            bar = tqdm(total=n, initial=self.k, unit="step", unit_scale=True, leave=False, mininterval=0.5)
        chunk = max(1, n // 200)
        if native is not None and bar is None:   # the kernel itself returns every 2 ms for signals and the limit
            chunk = max(chunk, 10_000)
        k = kk = self.k
        limit = self._limit
        loop0 = _time.perf_counter()
        try:
            while k < k_end and not ended:
                kk = k
                limit.check()
                due = k_end
                for m in manipulators:
                    if k and m.next_step(k) == k:     # step 0: initialize() did it
                        m.before_step(k)
                    d = m.next_step(k + 1)
                    if d is not None and d < due:
                        due = d
                stop = min(k_end, k + chunk, due)
                if after or before:
                    for kk in range(k, stop):
                        for f in before:
                            f(kk)
                        step(kk)
                        if ended:
                            break
                        record(kk)
                        for f in after:
                            f(kk)
                elif native is not None:
                    try:
                        kk = native.run(k, stop)
                    except BaseException:
                        kk = native.k
                        raise
                else:
                    for kk in range(k, stop):
                        step(kk)
                        if ended:
                            break
                        record(kk)
                if bar is not None:
                    bar.update(stop - k)
                k = stop
        except BaseException:
            self._k = kk
            raise
        finally:
            self.result.loop_time += _time.perf_counter() - loop0
            if bar is not None:
                bar.close()
        if ended:
            self._end_early(kk, after)
            self.k = kk + 1
        else:
            self.k = k
            self.result.steps = k

    def _end_early(self, k: int, after: Sequence[Any]) -> None:
        """A component asked to end the run in base step k: that step's row is the last one."""
        exp = self.experiment
        self.end_early(exp.start + k * exp.step, exp.start + (k + 1) * exp.step, k, after,
                       f" (step {k + 1} of {exp.n_steps})")
        self.result.steps = k + 1

    def end_early(self, t0: float, t1: float, k: int, after: Sequence[Any], where: str = "") -> float:
        """A component asked to end the run in the step from t0 to t1 (observers' step number k): the last row is at
        the time it stopped (FMI lastSuccessfulTime; t1 when it did not say or went past it; the earliest such time
        when several asked), with a note; that time. The variable-step loop (step_control.py) ends this way too."""
        first = min(self.algorithm.terminations, key=lambda e: _stop_time(e, t0, t1))
        time = _stop_time(first, t0, t1)
        self.recorder.record_at(time)
        for f in after:
            f(k)
        self.result.terminated = (first.component or "?", time)
        who = ", ".join(repr(e.component) for e in self.algorithm.terminations)
        self.algorithm.notes.append(f"component{'s' if len(self.algorithm.terminations) > 1 else ''} {who} asked to "
                                    f"end the simulation; the run ended normally at t = {time:.12g} s{where}, "
                                    f"before the stop time {self.experiment.stop:g} s")
        return time

    def _annotate(self, exc: CosimError) -> None:
        if isinstance(exc, ComponentError) and exc.time is None and hasattr(self, "_k"):
            k = self._k
            locate(exc, self.experiment.start + k * self.experiment.step, f"step {k} of {self.experiment.n_steps}")


def _stop_time(request: SimulationTerminated, t0: float, t1: float) -> float:
    """Where a request to end the run in the step from t0 to t1 puts the last row."""
    return request.time if request.time is not None and t0 < request.time < t1 else t1


def _nothing(k: int) -> None:
    pass


def _nothing_at_all() -> None:
    pass


def _lifecycle(comp: Any, method: str, *args: Any) -> None:
    """A lifecycle call into a component: whatever it raises becomes a ComponentError naming it (faults of the
    engine itself are not wrapped, so they reach the CLI as internal errors)."""
    try:
        getattr(comp, method)(*args)
    except (CosimError, KeyboardInterrupt):
        raise
    except Exception as exc:
        raise ComponentError(f"component {comp.name!r}: {method} raised {type(exc).__name__}: {exc}",
                             component=comp.name) from exc

