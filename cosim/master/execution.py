"""An execution: the lifecycle of every component, the stepping loop, observers and manipulators.

Whatever happens, every component is terminated or freed, the recorder writes every row computed
before a failure, and the failure names the component, the time and the cause.
"""
from __future__ import annotations

import signal
import threading
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.master.algorithm import Experiment, FixedStepAlgorithm
from cosim.core.errors import ComponentError, CosimError, SimulationTerminated
from cosim.master.manipulators import Event, ScheduledChanges
from cosim.master.observers import Observer, Recorder
from cosim.core.system import System

__all__ = ["Execution", "Experiment", "RunResult", "RunTimeout", "run_scenario"]


class RunTimeout(KeyboardInterrupt):
    """A run went past its wall-clock limit (Execution.timeout). An interruption, like Ctrl-C: the rows
    computed so far are kept, and `time` is the simulation time reached."""

    def __init__(self, limit: float, time: float | None = None) -> None:
        super().__init__(f"the run reached its time limit of {limit:g} s (wall clock)")
        self.limit = limit
        self.time = time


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
    """Runs a system over an experiment with a recorder, extra observers and timed changes."""

    def __init__(self, system: System, experiment: Experiment, record: Sequence[str] | None = None,
                 csv: str | Path | None = None, every: int = 1, events: Sequence[Event] = (),
                 observers: Sequence[Observer] = (), progress: bool = False, keep: bool = True,
                 precision: int = 12, chunk_rows: int = 1000, reuse: bool = False) -> None:
        """`reuse`: the caller has instantiated the components and keeps them for further runs (cosim.studies.sweep
        resets and reruns them): this execution neither instantiates nor frees them."""
        experiment.check()
        self.system = system
        self.experiment = experiment
        signals = system.expand(record) if record else system.all_outputs()
        self.recorder = Recorder(signals, csv=csv, every=every, keep=keep, precision=precision,
                                 chunk_rows=chunk_rows)
        self.observers: list[Observer] = [self.recorder, *observers]
        self.changes = ScheduledChanges(list(events))
        self.changes.bind(system, experiment.start, experiment.step, experiment.n_steps)
        self.algorithm = FixedStepAlgorithm(system, experiment, observed=signals)
        self.progress = progress
        self.reuse = reuse
        self.timeout: float | None = None   # wall-clock limit of execute(), s (RunTimeout past it)
        self.result = RunResult(csv=Path(csv) if csv is not None else None)

    def run(self):
        """Run to the stop time and return the recorded signals as a pandas DataFrame."""
        self.execute()
        return self.recorder.dataframe()

    def validate(self) -> RunResult:
        """Everything a run does before its first step (instantiate, set parameters and start values,
        initialise, prepare readers, writers and the compiled step, apply the events due at the start,
        start the observers), then terminate and free: no step is taken and nothing is written. A run
        whose validate() passed does not fail for a configuration reason."""
        return self.execute(steps=False)

    def execute(self, steps: bool = True) -> RunResult:
        exp, alg = self.experiment, self.algorithm
        members = [self.system.component(n) for n in alg.order]
        wall0 = _time.perf_counter()
        instantiated: list[Any] = []
        started: list[Observer] = []
        timer = self._arm_timer()
        try:
            for comp in members:
                if not self.reuse:
                    instantiated.append(comp)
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
            alg.prepare()
            self.changes.apply(0)
            alg.refresh()
            for obs in self.observers:
                obs.start(self)
                started.append(obs)
            if steps:
                self._loop()
            for comp in members:
                _lifecycle(comp, "terminate")
        except SimulationTerminated as exc:   # not from a step (those end the loop): during initialisation
            raise ComponentError(f"{exc} during initialisation, before the first step", component=exc.component,
                                 time=exp.start) from None
        except CosimError as exc:
            self._annotate(exc)
            raise
        except RunTimeout as exc:
            k = getattr(self, "_k", 0)
            exc.time = exp.start + k * exp.step
            exc.args = (f"{exc.args[0]} at t = {exc.time:.6g} s (step {k} of {exp.n_steps})",)
            raise
        finally:
            if timer:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, timer[0])
            for obs in started:
                try:
                    obs.finish()
                except Exception:
                    pass
            for comp in reversed(instantiated):
                comp.free()
            self.result.wall_time = _time.perf_counter() - wall0
            self.result.rows = self.recorder.rows_written
            self.result.notes = list(alg.notes)
        return self.result

    def _arm_timer(self) -> Any:
        """Start the wall-clock limit: SIGALRM interrupts Python code anywhere (a component that never
        returns) in the main thread; elsewhere (Dask worker threads) the loop checks between chunks of
        steps. Returns (the previous SIGALRM handler,) to restore, or ()."""
        self._deadline = None if self.timeout is None else _time.perf_counter() + self.timeout
        if self.timeout is None or not hasattr(signal, "setitimer") or \
                threading.current_thread() is not threading.main_thread():
            return ()
        limit = self.timeout

        def expired(signum: int, frame: Any) -> None:
            raise RunTimeout(limit)

        previous = signal.signal(signal.SIGALRM, expired)
        signal.setitimer(signal.ITIMER_REAL, limit)
        return (previous,)

    def _loop(self) -> None:
        n = self.experiment.n_steps
        step, observe = self.algorithm.step, self.recorder.observe
        extra = [o.observe for o in self.observers[1:]]
        changes = self.changes
        ended = self.algorithm.terminations
        bar = None
        if self.progress:
            from tqdm import tqdm
            bar = tqdm(total=n, unit="step", unit_scale=True, leave=False, mininterval=0.5)
        chunk = max(1, n // 200)
        k = kk = 0
        deadline = self._deadline
        loop0 = _time.perf_counter()
        try:
            while k < n and not ended:
                if deadline is not None and _time.perf_counter() > deadline:
                    kk = k
                    raise RunTimeout(self.timeout)
                if changes.next_step(k - 1) == k:
                    changes.apply(k)
                due = changes.next_step(k)
                stop = min(n, k + chunk, due if due is not None else n)
                if extra:
                    for kk in range(k, stop):
                        step(kk)
                        if ended:
                            break
                        observe(kk)
                        for o in extra:
                            o(kk)
                else:
                    for kk in range(k, stop):
                        step(kk)
                        if ended:
                            break
                        observe(kk)
                if bar is not None:
                    bar.update(stop - k)
                k = stop
        except BaseException:
            self._k = kk
            raise
        finally:
            self.result.loop_time = _time.perf_counter() - loop0
            if bar is not None:
                bar.close()
        if ended:
            self._end_early(kk, extra)
        else:
            self.result.steps = n

    def _end_early(self, k: int, extra: Sequence[Any]) -> None:
        """A component asked to end the run in base step k: that step's row is the last one, at the time the
        component stopped (FMI lastSuccessfulTime; the end of the step when it did not say or went past it)."""
        exp = self.experiment
        t0, t1 = exp.start + k * exp.step, exp.start + (k + 1) * exp.step
        first = self.algorithm.terminations[0]
        time = first.time if first.time is not None and t0 < first.time < t1 else t1
        self.recorder.record_at(time)
        for o in extra:
            o(k)
        self.result.steps = k + 1
        self.result.terminated = (first.component or "?", time)
        who = ", ".join(repr(e.component) for e in self.algorithm.terminations)
        self.algorithm.notes.append(f"component{'s' if len(self.algorithm.terminations) > 1 else ''} {who} asked to "
                                    f"end the simulation; the run ended normally at t = {time:.12g} s "
                                    f"(step {k + 1} of {exp.n_steps}), before the stop time {exp.stop:g} s")

    def _annotate(self, exc: CosimError) -> None:
        if isinstance(exc, ComponentError) and exc.time is None and hasattr(self, "_k"):
            k = self._k
            exc.time = self.experiment.start + k * self.experiment.step
            exc.args = (f"{exc.args[0]} at t = {exc.time:.6g} s (step {k} of {self.experiment.n_steps})",)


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


def run_scenario(scenario: Any, csv: str | Path | None = None, progress: bool = False,
                 keep: bool = True):
    """Run a loaded scenario (cosim.formats.scenario.Scenario); return the recorded DataFrame.

    `csv` overrides the scenario's [output] csv; pass False to write no file.
    """
    execution = scenario.execution(csv=csv, progress=progress, keep=keep)
    return execution.run()
