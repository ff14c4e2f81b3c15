"""An execution: the lifecycle of every component, the stepping loop, observers and manipulators.

Three phases, which Execution.execute() runs in a row and Simulation (simulation.py) drives one by one:
initialize() (instantiate ... exit_initialization, the step plan, the events due at the start, the
observers' start), run_steps(k_end) (base steps up to k_end, in chunks with no manipulator due) and
finish() (terminate, the observers' finish, free; also after a failure). Whatever happens, every
component is terminated or freed, the recorder writes every row computed before a failure, and the
failure names the component, the time and the cause.
"""
# long module: the lifecycle, the three phases and the stepping loop in its forms (observed, native, Python chunks)
from __future__ import annotations

import math
import sys
import threading
import time as _time
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cosim.core import interrupts
from cosim.core.errors import ComponentError, ConfigError, CosimError, SimulationTerminated, locate
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.master.algorithm import FixedStepAlgorithm
from cosim.master.algorithm_base import Algorithm
from cosim.master.compiled_step import call_in_progress
from cosim.master.coupling import IteratedAlgorithm
from cosim.master.event_rows import EventRows, records_events
from cosim.master.execution_options import RECORDING, ExecutionOptions, options_from
from cosim.master.failures import lifecycle
from cosim.master.manipulators import Event, Manipulator, ScheduledChanges
from cosim.master.native import native_run
from cosim.master.observers import Observer, RunView, overrides
from cosim.master.real_time import RealTimePacer
from cosim.master.recorder import Recorder
from cosim.master.step_control import VariableStepAlgorithm
from cosim.master.timeout import RunTimeout, WallClockLimit

__all__ = ["Execution", "ExecutionOptions", "Experiment", "RunResult", "RunTimeout", "algorithm_for"]
_EPS = 1e-9     # relative to the base step: times closer than this are the same instant


def algorithm_for(system: System, experiment: Experiment) -> Algorithm:
    """The algorithm an experiment asks for: step control, iterated loops, or the plain fixed-step one."""
    if experiment.step_control is not None:
        return VariableStepAlgorithm(system, experiment)
    if experiment.coupling is not None and experiment.coupling.iterate:
        return IteratedAlgorithm(system, experiment)
    return FixedStepAlgorithm(system, experiment)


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


def _refuse(name: str) -> Any:
    """The setter of an option's attribute: an error, where a plain attribute would be written and then ignored."""
    def refuse(self: "Execution", value: Any) -> None:
        raise AttributeError(f"Execution.{name} is one of its options: give it as Execution(..., {name}=...) or "
                             f"options=ExecutionOptions({name}=...), or Execution.configure({name}=...) before the run")
    return refuse


def _read_only(name: str) -> property:
    return property(lambda self: getattr(self.options, name), _refuse(name), doc=f"options.{name} (read-only)")


class Execution:
    """Runs a system over an experiment with a recorder, extra observers, manipulators and timed changes.

    Parameters
    ----------
    system: the components and connections to run.
    experiment: the time grid and the master's settings (algorithm, coupling, step control, native, ...).
    record, csv, every, progress, keep, precision, chunk_rows, reuse, debug: as the ExecutionOptions of the same
        names (the keywords of earlier versions; give either these or `options`).
    events: timed set and ramp events (cosim.master.manipulators.Event), run as a manipulator.
    observers: told of every step after the recorder (cosim.master.observers.Observer).
    manipulators: change values between steps (cosim.master.manipulators.Manipulator).
    options: how the execution runs and records, as one ExecutionOptions.
    algorithm: the master algorithm (cosim.master.algorithm_base.Algorithm) of `system` and `experiment`; None: the one
        the experiment asks for (algorithm_for).
    """

    debug = _read_only("debug")
    progress = _read_only("progress")
    reuse = _read_only("reuse")
    timeout = _read_only("timeout")
    timeout_since = _read_only("timeout_since")

    def __init__(self, system: System, experiment: Experiment, record: Sequence[str] | None = None,
                 csv: str | Path | None = None, every: int = 1, events: Sequence[Event] = (),
                 observers: Sequence[Observer] = (), progress: bool = False, keep: bool = True,
                 precision: int = 12, chunk_rows: int = 1000, reuse: bool = False, *,
                 manipulators: Sequence[Manipulator] = (), debug: bool = False,
                 options: ExecutionOptions | None = None, algorithm: Algorithm | None = None) -> None:
        options = options_from(options, record=record, csv=csv, every=every, progress=progress, keep=keep,
                               precision=precision, chunk_rows=chunk_rows, reuse=reuse, debug=debug)
        experiment.check()
        self.options = options
        self.system = system
        self.experiment = experiment
        signals = system.expand(options.record) if options.record else system.all_outputs()
        self.recorder = Recorder(signals, csv=options.csv, every=options.every, keep=options.keep,
                                 precision=options.precision, chunk_rows=options.chunk_rows)
        self.observers: list[Observer] = [self.recorder, *observers]
        if experiment.real_time is not None:
            self.observers.append(RealTimePacer(experiment.real_time))
        self.changes = ScheduledChanges(list(events))
        self.changes.check(system, experiment.start, experiment.step, experiment.n_steps)
        self.manipulators: list[Manipulator] = [self.changes, *manipulators]
        self.algorithm = algorithm if algorithm is not None else algorithm_for(system, experiment)
        self.algorithm.notes[:0] = options.notes
        self.algorithm.event_rows = self.recorder if options.event_rows else None
        self._signals = signals
        self._native: Any = None
        self._event_rows: EventRows | None = None    # [output] events for model-exchange components
        self.result = RunResult(csv=Path(options.csv) if options.csv is not None else None)
        self.k = 0                           # the next base step to take
        self.t = float(experiment.start)     # the time reached by a variable-step algorithm
        self._observed_steps = 0             # the steps observers were told of with a variable-step algorithm
        self._members: list[Any] = []
        self._instantiated: list[Any] = []
        self._started: list[Any] = []
        self._limit = WallClockLimit(None)
        self._wall0 = 0.0
        self._failed_step: int | None = None    # the base step a failure happened in
        self._initialized = False
        self._unhook: Any = _nothing_at_all
        self._context = ExitStack()

    @property
    def native(self) -> bool:
        """The native kernel is wanted: the experiment's native and the options' native."""
        return self.experiment.native and self.options.native

    native = native.setter(_refuse("native"))

    def configure(self, **changes: Any) -> None:
        """Change how the run runs before it starts (debug, native, progress, reuse, timeout, timeout_since): a
        new `options`. What is recorded is fixed at construction (the recorder is made then); ConfigError once the
        run has started."""
        fixed = [k for k in changes if k in RECORDING]
        if fixed:
            raise ConfigError(f"Execution.configure({', '.join(fixed)}): what is recorded is given at construction "
                              "(Execution(..., options=ExecutionOptions(...)))")
        if self._initialized:
            raise ConfigError(f"Execution.configure({', '.join(changes)}): the execution has started; options are "
                              "given before initialize()")
        self.options = replace(self.options, **changes)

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
        self._initialized = True
        if self.options.context is not None:
            self._context.enter_context(self.options.context())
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
                    lifecycle(comp, "instantiate")
            for comp in members:
                lifecycle(comp, "setup", exp.start, exp.stop)
            for comp in members:
                lifecycle(comp, "enter_initialization")
            alg.initialize(self._signals, debug=self.debug)
            for m in self.manipulators:
                m.start(self)
                self._started.append(m)
                m.before_step(0)     # always: what is due at the start is set before the start values are read
            alg.start()
            view = RunView(exp, self.system, alg.slots, self._time_after, alg.notes)
            for obs in self.observers:
                obs.start(view)
                self._started.append(obs)
            if self.options.event_rows and alg.events is None:   # model exchange (prepare checked there is one)
                self._event_rows = EventRows(self.recorder, [c.component for c in alg.step_plan.components
                                                             if records_events(c.component)])
            if self.native and not self.debug and alg.python_only:
                alg.notes.append(f"native stepping: off, {alg.python_only} runs in the Python step")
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
            if self.algorithm.variable_step:
                exp = self.experiment
                self._variable_loop(exp.stop if k_end == exp.n_steps else exp.start + k_end * exp.step)
                self.k = k_end
                return
            self._loop(k_end)

    def finish(self, ok: bool = True) -> None:
        """Terminate (after a successful run), tell observers and manipulators, free every component."""
        try:
            if ok:
                with self._failures():
                    for comp in self._members:
                        lifecycle(comp, "terminate")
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
            self._native = None                  # its tables point into the components' buffers
            if self._event_rows is not None:
                self._event_rows.close()
                self._event_rows = None
            for comp in reversed(self._instantiated):
                comp.free()
            self._instantiated = []
            self._context.close()
            self.result.wall_time = _time.perf_counter() - self._wall0
            self.result.rows = self.recorder.rows_written
            self.result.notes = list(self.algorithm.notes)
        if error is not None:
            raise error

    def _time_after(self, k: int) -> float:
        """The time of the values after observers' step k (the variable-step loop's time with step control)."""
        if self.algorithm.variable_step:
            return self.t
        return self.experiment.start + (k + 1) * self.experiment.step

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
            k = self._failed_step or 0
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
        elif self._event_rows is not None:
            exp = self.experiment
            step = self._event_rows.around(step, float(exp.start), float(exp.step), self.recorder.every)
        after = [f for o in self.observers if o is not self.recorder and (f := overrides(o, "after_step"))]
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
            self._failed_step = kk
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

    def _variable_loop(self, t_end: float) -> None:
        """The loop of a variable-step algorithm up to t_end: the manipulators due at base-step times (break points
        a step does not cross), one accepted step at a time, recorded at every `every`-th step and at t_end."""
        exp, alg, recorder, event_rows = self.experiment, self.algorithm, self.recorder, self._event_rows
        t0, base = float(exp.start), float(exp.step)
        ended = alg.terminations
        after = [f for o in self.observers if o is not recorder and (f := overrides(o, "after_step"))]
        before = [f for o in self.observers if (f := overrides(o, "before_step"))]
        bar = None
        if self.progress:
            from tqdm import tqdm
            bar = tqdm(total=exp.stop - t0, initial=self.t - t0, unit="s", leave=False, mininterval=0.5,
                       bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated")
        loop0 = _time.perf_counter()
        try:
            while t_end - self.t > _EPS * base and not ended:
                self._limit.check()
                for f in before:
                    f(self._observed_steps)
                t = self.t
                if event_rows is not None:
                    event_rows.save()
                t_new = alg.do_step(t, min(t_end, self._manipulate_at(t)))
                recorded = (self._observed_steps + 1) % recorder.every == 0 or t_end - t_new <= _EPS * base
                if event_rows is not None:
                    event_rows.write(t_new, recorded and not ended)
                if ended:
                    self.t = self.end_early(t, t_new, self._observed_steps, after)
                    self._observed_steps += 1
                    break
                self.t = t_new
                self._observed_steps += 1
                if recorded:
                    recorder.record_at(t_new)
                for f in after:
                    f(self._observed_steps - 1)
                if bar is not None:
                    bar.update(t_new - t)
        except CosimError as exc:
            if isinstance(exc, ComponentError) and exc.time is None:
                locate(exc, self.t, f"step control: in the step after {self._observed_steps} accepted steps")
            raise
        except RunTimeout as exc:
            if exc.time is None:
                locate(exc, self.t, f"step control, {self._observed_steps} accepted steps")
            raise
        finally:
            self.result.loop_time += _time.perf_counter() - loop0
            self.result.steps = self._observed_steps
            if bar is not None:
                bar.close()

    def _manipulate_at(self, t: float) -> float:
        """Apply the manipulators due at t (a variable-step time); the time the next one is due (inf: none)."""
        exp = self.experiment
        t0, base = float(exp.start), float(exp.step)
        k = math.ceil((t - t0) / base - _EPS)       # the first base step at or after t
        on_grid = abs(t0 + k * base - t) <= _EPS * base
        nxt = math.inf
        for m in self.manipulators:
            d = m.next_step(k)
            if d == k and on_grid:
                if k:                      # step 0: initialize() did it
                    m.before_step(k)
                d = m.next_step(k + 1)
            if d is not None:
                nxt = min(nxt, t0 + d * base)
        return nxt

    def _end_early(self, k: int, after: Sequence[Any]) -> None:
        """A component asked to end the run in base step k: that step's row is the last one."""
        exp = self.experiment
        self.end_early(exp.start + k * exp.step, exp.start + (k + 1) * exp.step, k, after,
                       f" (step {k + 1} of {exp.n_steps})")
        self.result.steps = k + 1

    def end_early(self, t0: float, t1: float, k: int, after: Sequence[Any], where: str = "") -> float:
        """A component asked to end the run in the step from t0 to t1 (observers' step number k): the last row is at
        the time it stopped (FMI lastSuccessfulTime; t1 when it did not say or went past it; the earliest such time
        when several asked), with a note; that time. The loop of a variable-step algorithm ends this way too."""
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
        k = self._failed_step
        if isinstance(exc, ComponentError) and exc.time is None and k is not None:
            locate(exc, self.experiment.start + k * self.experiment.step, f"step {k} of {self.experiment.n_steps}")


def _stop_time(request: SimulationTerminated, t0: float, t1: float) -> float:
    """Where a request to end the run in the step from t0 to t1 puts the last row."""
    return request.time if request.time is not None and t0 < request.time < t1 else t1


def _nothing(k: int) -> None:
    pass


def _nothing_at_all() -> None:
    pass
