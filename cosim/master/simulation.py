"""Running a system or a scenario: simulate(system, ...) in one call, or Simulation step by step.

    with Simulation(load_scenario("scenarios/paper_smc_2hz.toml")) as sim:
        sim.advance_to(0.5)
        force = sim.get("plant.F_L")
        sim.set("controller.K", 1e6)
        sim.step()
        df = sim.results()

run_scenario is this loop without the stops.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from cosim.core.errors import ComponentError, ConfigError, CosimError
from cosim.core.experiment import Experiment
from cosim.core.system import System, parse_signal
from cosim.master.execution import Execution, ExecutionOptions, RunResult
from cosim.master.manipulators import Manipulator, run_time_value
from cosim.master.observers import Observer


class ExecutionSource(Protocol):
    """Anything that makes an Execution, such as a Scenario from cosim.formats."""

    def execution(self, csv: Any = None, progress: bool = False, keep: bool = True,
                  options: ExecutionOptions | None = None) -> Execution: ...


class Simulation:
    """Drive a run step by step: a context manager around an Execution's three phases.

    Entering initialises every component and starts observers and manipulators; leaving terminates and frees them
    (also after an error). Between, step(n) and advance_to(t) take base steps, get/set read and change
    values, results() gives the rows recorded so far. Events, observers and manipulators run as in a run.

    Parameters
    ----------
    source: an Execution, or anything with .execution(csv=, progress=, keep=, options=) (a Scenario).
    csv: no file is written unless asked, as fmpy.simulate_fmu: a path writes there, True writes to the
        scenario's [output] csv (which `cosim run` uses); None or False writes none. Only for a scenario (an
        Execution has its own).
    progress, keep: as ExecutionOptions (for a scenario).
    debug: run the interpreted step (cosim.master.step), the same results.
    timeout: wall-clock limit, s, from entering (RunTimeout past it).
    observers, manipulators: added after the execution's own.
    """

    def __init__(self, source: Execution | ExecutionSource, *, csv: str | Path | None | bool = None,
                 progress: bool = False, debug: bool = False, timeout: float | None = None,
                 observers: Sequence[Observer] = (), manipulators: Sequence[Manipulator] = (),
                 keep: bool = True) -> None:
        if isinstance(source, Execution):
            execution = source
            changes = {**({"debug": True} if debug else {}), **({"timeout": timeout} if timeout is not None else {})}
            if changes:
                execution.configure(**changes)
        else:
            options = ExecutionOptions(debug=debug, timeout=timeout)
            execution = source.execution(csv=_csv_target(csv), progress=progress, keep=keep, options=options)
        execution.observers.extend(observers)
        execution.manipulators.extend(manipulators)
        self.execution = execution
        self._entered = False

    # lifecycle ---------------------------------------------------------------------------------------
    def __enter__(self) -> "Simulation":
        try:
            self.execution.initialize()
        except BaseException:
            self.execution.finish(ok=False)
            raise
        self._entered = True
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self._entered = False
        self.execution.finish(ok=exc_type is None)

    # time ------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The current time, t0 + k h (the end time of a run a component ended early)."""
        ex = self.execution
        if ex.result.terminated is not None:
            return ex.result.terminated[1]
        return ex.experiment.start + ex.k * ex.experiment.step

    @property
    def result(self) -> RunResult:
        return self.execution.result

    def step(self, n: int = 1) -> None:
        """Take n base steps."""
        self._check_running()
        ex = self.execution
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise ConfigError(f"step(n): n must be a whole number >= 0, not {n!r}")
        if ex.k + n > ex.experiment.n_steps:
            raise ConfigError(f"step({n}) at t = {self.time:.12g} s goes past the stop time "
                              f"{ex.experiment.stop:g} s ({ex.experiment.n_steps - ex.k} steps left)")
        ex.run_steps(ex.k + n)

    def advance_to(self, t: float) -> None:
        """Take base steps up to the first grid point at or after t (within 1e-9 of a step)."""
        self._check_running()
        exp = self.execution.experiment
        if not isinstance(t, (int, float)) or isinstance(t, bool) or not math.isfinite(t):
            raise ConfigError(f"advance_to(t): t must be a number of seconds, not {t!r}")
        k = max(0, math.ceil((t - exp.start) / exp.step - 1e-9))
        if k > exp.n_steps:
            raise ConfigError(f"advance_to({t!r}): past the stop time {exp.stop:g} s")
        if k < self.execution.k:
            raise ConfigError(f"advance_to({t!r}): the simulation is already at t = {self.time:.12g} s and cannot go "
                              "back in time")
        self.execution.run_steps(k)

    def run(self) -> RunResult:
        """Run to the stop time."""
        self._check_running()
        self.execution.run_steps(self.execution.experiment.n_steps)
        return self.execution.result

    # values ------------------------------------------------------------------------------------------
    def get(self, signal: str) -> Any:
        """The current value of "component.variable"."""
        cname, vname = parse_signal(signal, "get: ")
        comp = self.execution.system.component(cname, "get: ")
        var = comp.variable(vname)
        slot = self.execution.algorithm.slots.get((cname, var.name))
        if slot is not None and self._entered:
            buf, j = slot
            return buf[j]
        try:
            return comp.get([var.name])[0]
        except CosimError:
            raise
        except Exception as exc:
            raise ComponentError(f"component {cname!r}: reading {vname!r} raised {type(exc).__name__}: {exc}",
                                 component=cname) from exc

    def set(self, signal: str, value: Any) -> None:
        """Set an unconnected input or a tunable parameter, from the next step on."""
        self._check_running()
        cname, vname = parse_signal(signal, "set: ")
        system = self.execution.system
        comp = system.component(cname, "set: ")
        var = comp.variable(vname)
        value = run_time_value(signal, var, value, (cname, var.name) in system.driven_inputs(), "set: ")
        try:
            comp.set({var.name: value})
        except CosimError:
            raise
        except Exception as exc:
            raise ComponentError(f"component {cname!r}: setting {vname!r} = {value!r} raised "
                                 f"{type(exc).__name__}: {exc}", component=cname) from exc

    def results(self):
        """The rows recorded so far as a pandas DataFrame (also written to the CSV file, if any)."""
        recorder = self.execution.recorder
        recorder.flush()
        return recorder.dataframe()

    def _check_running(self) -> None:
        if not self._entered:
            raise ConfigError("the simulation is not running: use it as `with Simulation(...) as sim:`")


def _csv_target(csv: str | Path | bool | None) -> str | Path | None | bool:
    """Simulation's `csv` as Scenario.execution takes it (None there is the scenario's [output] csv)."""
    if csv is True:
        return None
    return False if csv is None or csv is False else csv


def simulate(system: System, start: float = 0.0, stop: float = 1.0, step: float = 1e-3,
             algorithm: str = "gauss-seidel", record: Sequence[str] | None = None, **options):
    """Run the system and return the recorded signals as a pandas DataFrame (one column per recorded signal
    after `time`, one row per recorded step), as fmpy.simulate_fmu does for one FMU.

    Parameters
    ----------
    system: the components and connections (cosim.core.system.System).
    start, stop, step: the experiment's start and stop time and its base communication step, s.
    algorithm: "gauss-seidel" or "jacobi".
    record: the signals to record ("component.variable" names or shell patterns); None: every output.
    options: the experiment's other settings (input_approximation, strict_fixed_step, coupling, step_control,
        real_time; see cosim.core.experiment.Experiment), the rest go to Execution (csv, every, events,
        observers, manipulators, progress, precision, debug, ...).
    """
    exp = Experiment(start=start, stop=stop, step=step, algorithm=algorithm,
                     input_approximation=options.pop("input_approximation", "zoh"),
                     strict_fixed_step=options.pop("strict_fixed_step", False),
                     coupling=options.pop("coupling", None),
                     step_control=options.pop("step_control", None), real_time=options.pop("real_time", None))
    return Execution(system, exp, record=record, **options).run()


def run_scenario(scenario: Any, csv: str | Path | bool | None = None, progress: bool = False,
                 keep: bool = True):
    """Run a loaded scenario (cosim.formats.scenario.Scenario); return the recorded DataFrame.

    No file unless asked: `csv` = a path writes the CSV there, True to the scenario's [output] csv.
    """
    with Simulation(scenario, csv=csv, progress=progress, keep=keep) as sim:
        sim.run()
        return sim.results()
