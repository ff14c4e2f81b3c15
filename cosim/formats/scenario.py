"""The scenario data model every format reads into: components, connections, experiment, output and events.

`Scenario.build()` constructs the system; `Scenario.execution()` prepares a run. The readers are
cosim.formats.toml_scenario (TOML) and cosim.formats.ssp_import (SSP); cosim.formats.load picks one by the path.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.core.component import Component
from cosim.core.errors import ConfigError, CosimError, did_you_mean
from cosim.core.experiment import Experiment
from cosim.core.loading import load_object
from cosim.core.system import System
from cosim.core.variables import BadValue, convert
from cosim.fmi import call_log
from cosim.fmi.resolvers import resolve_fmu
from cosim.master.manipulators import Event

if TYPE_CHECKING:
    from cosim.master.execution import Execution, ExecutionOptions


@dataclass
class ComponentSpec:
    """One component as a scenario describes it, after merging its config file."""

    name: str
    fmu: Path | str | None = None
    cls: str | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    step_multiplier: int = 1
    input_approximation: str | None = None
    event_mode: bool | None = None          # FMI 3.0 event mode (cosim.master.events); None: [experiment] event_mode
    fmi_version: str = "2.0"
    validate: bool = True
    interface: str = "auto"                 # "auto" | "co-simulation" | "model-exchange" (cosim.fmi.model_exchange)
    map: dict[str, Any] = field(default_factory=dict)      # scenario name -> FMU name (cosim.fmi.mapping)
    solver: dict[str, Any] = field(default_factory=dict)   # model-exchange integrator options
    isolate: bool | None = None             # run the FMU in a worker process (cosim.fmi.isolation.proxy); None: [experiment]
    timeout: float | None = None            # per-call timeout of an isolated FMU, seconds
    source: str | None = None               # a data file played as outputs (cosim.core.data_source)
    source_options: dict[str, Any] = field(default_factory=dict)   # SOURCE_KEYS
    base_dir: Path = Path(".")
    where: str = ""
    set_options: dict[str, Any] = field(default_factory=dict)   # variable -> its --set (overrides.SetOption), for messages
    configs: tuple[Path, ...] = ()          # the config files merged into this spec, outermost first
    compiled: bool | None = None            # the component's own `compiled` key (cosim.formats.variants)
    ticks: dict[str, list[float]] = field(default_factory=dict)   # triggered input clock -> the times it ticks

    def create(self) -> Component:
        """Load the FMU or construct the Python class, then apply the parameters."""
        if self.fmu is not None and self.isolate:
            from cosim.fmi.isolation.proxy import DEFAULT_TIMEOUT, IsolatedFMUComponent, IsolatedMEComponent

            if self.interface == "scheduled-execution":
                raise ConfigError(f"{self.where}: isolate = true runs co-simulation and model-exchange FMUs, not "
                                  "interface = \"scheduled-execution\"")
            timeout = self.timeout or DEFAULT_TIMEOUT
            comp: Component = (IsolatedMEComponent(self.name, self.resolve_fmu(), validate=self.validate,
                                                   timeout=timeout, solver=self.solver)
                               if self._model_exchange() else
                               IsolatedFMUComponent(self.name, self.resolve_fmu(), validate=self.validate,
                                                    timeout=timeout))
        elif self.fmu is not None:
            from cosim.fmi.opening import open_fmu

            comp = open_fmu(self.name, self.resolve_fmu(), self.interface, self.validate, self.solver)
        elif self.source is not None:
            from cosim.core.data_source import DataSource

            comp = DataSource(self.name, self.resolve_source(), where=self.where, **self.source_options)
        else:
            comp = self._construct()
        if self.map:
            from cosim.fmi.mapping import RenamedComponent

            if comp.interface == "scheduled-execution":   # its partitions, clocks and inputs are driven on the FMU itself
                comp.free()
                raise ConfigError(f"{self.where}: map renames co-simulation and model-exchange FMUs, not "
                                  "interface = \"scheduled-execution\" (connect its variables by their own names)")
            try:
                comp = RenamedComponent(comp, self.map, self.where)
            except BaseException:
                comp.free()
                raise
        self.apply_parameters(comp)
        if self.ticks:
            from cosim.fmi.event_mode import give_ticks

            try:
                give_ticks(comp, self.ticks, self.where)
            except BaseException:
                comp.free()
                raise
        return comp

    def _model_exchange(self) -> bool:
        """Whether the FMU runs as model exchange: asked for, or (interface = "auto") the only interface it has."""
        if self.interface != "auto":
            return self.interface == "model-exchange"
        from cosim.fmi.opening import model_exchange_only

        return self.offers_only(model_exchange_only)

    def offers_only(self, only: Callable[[Path], bool]) -> bool:
        """`only(path)` of the FMU (cosim.fmi.opening's model_exchange_only, scheduled_execution_only); False for an
        FMU that is missing or unreadable (opening it reports that)."""
        path = self.resolve_fmu()
        try:
            return path.is_file() and only(path)
        except Exception:
            return False

    def resolve_fmu(self) -> Path:
        """The FMU's path: `prefix:name` (builtin:...) through its resolver, else relative to base_dir."""
        return resolve_fmu(self.fmu, self.fmi_version, self.base_dir)

    def input_files(self) -> list[Path]:
        """The files this component is read from: its configs, its FMU or data file, the .py file of its class."""
        files = list(self.configs)
        if self.fmu is not None:
            files.append(self.resolve_fmu())
        if self.source is not None:
            files.append(self.resolve_source())
        module = str(self.cls or "").partition(":")[0]
        if module.endswith(".py"):
            files.append(Path(module) if Path(module).is_absolute() else self.base_dir / module)
        return files

    def resolve_source(self) -> Path:
        path = Path(str(self.source))
        return path if path.is_absolute() else (self.base_dir / path)

    def _construct(self) -> Component:
        assert self.cls is not None
        cls = load_object(self.cls, self.base_dir, self.where)
        if not (isinstance(cls, type) and issubclass(cls, Component)):
            raise ConfigError(f"{self.where}: {self.cls!r} is not a cosim Component subclass")
        try:
            return cls(self.name)
        except CosimError:
            raise
        except Exception as exc:
            raise ConfigError(f"{self.where}: constructing {self.cls!r} failed: {type(exc).__name__}: {exc}") from None

    def apply_parameters(self, comp: Component) -> None:
        """Check every value strictly against its variable's type (and declared range), then set them."""
        values = {}
        for key, value in self.parameters.items():
            option = self.set_options.get(key)
            where = f"--set {option.option}: " if option else f"{self.where}: parameters: "
            var = comp.variable(key) if key in comp.variables else None
            if var is None:
                raise ConfigError(f"{where}component {self.name!r} has no variable {key!r}"
                                  f"{did_you_mean(key, comp.variables)}")
            if not var.settable("instantiated"):
                raise ConfigError(f"{where}{self.name}.{key} is {_article(var.causality)} and cannot be "
                                  "set; parameters and inputs can")
            if option and var.kind in ("string", "binary") and not isinstance(value, str):
                value = option.text
            if var.kind == "float" and isinstance(value, (int, float)) and not isinstance(value, bool) and (
                    var.min is not None and value < var.min or var.max is not None and value > var.max):
                bounds = (f"[{var.min!r}" if var.min is not None else "(-inf") + ", " + (
                    f"{var.max!r}]" if var.max is not None else "inf)")
                raise ConfigError(f"{where}{self.name}.{key} = {value!r} is outside its declared range {bounds}")
            try:
                values[key] = convert(value, var, text=option is not None)
            except BadValue as exc:
                raise ConfigError(f"{where}{self.name}.{exc}") from None
        comp.set(values)


@dataclass
class OutputSpec:
    csv: Path | None = None
    variables: list[str] | None = None
    every: int = 1
    precision: int = 12
    fmi_log: bool = False            # write every FMI call to <csv>.fmi.log (cosim.fmi.call_log)
    events: bool = False             # rows just before and after each event (FMI 3.0 event mode, model exchange)
    where: str | None = None         # where `variables` came from, for messages (None: the file's [output])


@dataclass
class Scenario:
    """A parsed scenario: build its system, or run it (cosim.master.simulation.run_scenario)."""

    path: Path
    experiment: Experiment
    components: dict[str, ComponentSpec]
    connections: list[dict[str, Any]]
    output: OutputSpec
    events: list[Event]
    order: list[str]
    notes: list[str] = field(default_factory=list)   # what loading decided for the user (e.g. not isolated)

    def input_files(self) -> list[Path]:
        """Every file the scenario is read from: itself, then each component's (configs, FMUs, data, .py)."""
        return [self.path, *(f for spec in self.components.values() for f in spec.input_files())]

    def csv_path(self) -> Path:
        """Where `cosim run` writes without -o: [output] csv, else results/<name>.csv next to the scenario file."""
        return self.output.csv or self.path.parent / "results" / f"{self.path.stem}.csv"

    def fmi_log_path(self, csv: Path | None) -> Path:
        """Where [output] fmi_log writes the FMI calls: beside the run's CSV (beside csv_path() for a run that
        writes none)."""
        return Path(csv if csv is not None else self.csv_path()).with_suffix(".fmi.log")

    def build(self) -> System:
        """Construct every component and check every connection."""
        system = System(order=list(self.order))
        created: list[Component] = []
        try:
            for spec in self.components.values():
                comp = spec.create()
                created.append(comp)
                system.add(comp, spec.step_multiplier, spec.input_approximation, spec.event_mode)
            for c in self.connections:
                system.connect(c["from"], c["to"], c.get("gain", 1.0), c.get("offset", 0.0), where=c["where"])
            self.refuse_set_on_driven_inputs(system)
            system.stepping_order()
            self.check_output_variables(system)
        except BaseException:
            for comp in created:
                comp.free()
            raise
        return system

    def refuse_set_on_driven_inputs(self, system: System) -> None:
        """--set on an input a connection drives would be overwritten by the connection before the first step, so the
        run would ignore it silently (Simulation.set refuses the same)."""
        for spec in self.components.values():
            for key, option in spec.set_options.items():
                var = system.component(spec.name).variables.get(key)
                driver = next((c for c in system.inputs_of(spec.name) if var is not None and c.dst_var == var.name),
                              None)
                if driver is not None:
                    raise ConfigError(f"--set {option.option}: {spec.name}.{key} is driven by the connection from "
                                      f"{driver.src}.{driver.src_var}, which overwrites it every step; set the "
                                      "source instead, or remove the connection")

    def check_output_variables(self, system: System) -> None:
        """[output] variables against the built system; a typo names the file and the key."""
        if self.output.variables:
            where = self.output.where or f"{self.path}: [output] variables: "
            try:
                system.expand(self.output.variables, where)
            except ConfigError as exc:   # a variable's own error does not say where the name was written
                raise ConfigError(str(exc) if str(exc).startswith(where) else where + str(exc)) from None

    def execution(self, csv: str | Path | None | bool = None, progress: bool = False, keep: bool = True,
                  options: ExecutionOptions | None = None) -> Execution:
        """The scenario built into an Execution: its [output] (what to record, every, precision) and events, with
        `options` (an ExecutionOptions: debug, native, timeout, ...) for how it runs. `csv`: None writes to
        [output] csv, False writes none, a path writes there."""
        from cosim.master.execution import Execution, ExecutionOptions

        system = self.build()
        target = self.output.csv if csv is None else (None if csv is False else Path(csv))
        options = replace(options or ExecutionOptions(), record=self.output.variables, csv=target,
                          every=self.output.every, precision=self.output.precision, progress=progress, keep=keep,
                          event_rows=self.output.events, notes=tuple(self.notes))
        if self.output.fmi_log and options.context is None:
            options = replace(options, context=partial(call_log.recording, self.fmi_log_path(target)))
        try:
            return Execution(system, self.experiment, events=self.events, options=options)
        except BaseException:
            for comp in system.components:
                comp.free()
            raise


def check_interface(value: Any, where: str) -> str:
    from cosim.fmi.opening import INTERFACES

    if value not in INTERFACES:
        raise ConfigError(f"{where}: interface {value!r} is not one of {INTERFACES}{did_you_mean(str(value), INTERFACES)}")
    return value


def parse_ticks(table: Any, where: str) -> dict[str, list[float]]:
    """`ticks = { clock = [t1, t2, ...] }`: the times the master ticks a triggered input clock (`where` names the key)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table {{ clock = [0.0, 1.0] }}, not {table!r}")
    ticks = {}
    for clock, times in table.items():
        what = f"{where}.{clock} must be a list of times in s, e.g. [0.0, 1.0, 8.0]"
        if not isinstance(times, list) or not all(isinstance(t, (int, float)) and not isinstance(t, bool)
                                                  for t in times):
            raise ConfigError(f"{what}, not {times!r}")
        ticks[clock] = [float(t) for t in times]
    return ticks


def _article(word: str) -> str:
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def check_stop_time(stop_time: float, start: float, step: float | None) -> None:
    """The --stop-time value against the file's start and step (when given); errors name the option.

    A bad start or step is the file's mistake, reported by the experiment's own check."""
    if not isinstance(stop_time, (int, float)) or not math.isfinite(stop_time):
        raise ConfigError(f"--stop-time {stop_time!r}: must be a finite number of seconds")
    stop = float(stop_time)
    if not (isinstance(start, float) and math.isfinite(start)):
        return
    if stop <= start:
        raise ConfigError(f"--stop-time {stop:g}: must be after the start time {start:g} s")
    if not (isinstance(step, float) and math.isfinite(step) and step > 0):
        return
    n = (stop - start) / step
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ConfigError(f"--stop-time {stop:g}: must be a whole number of steps of {step:g} s after the start "
                          f"time {start:g} s, e.g. --stop-time {start + math.ceil(n) * step:.12g}")


def isolate_if_possible(spec: ComponentSpec) -> list[str]:
    """Isolate the FMU of `spec` (--isolate-all, [experiment] isolate): co-simulation and model exchange alike (a
    model-exchange FMU is integrated in its worker process); a scheduled-execution FMU, which the worker cannot
    run, stays in the master process with a note. The notes."""
    from cosim.fmi.opening import scheduled_execution_only

    scheduled = spec.interface == "scheduled-execution" or (spec.interface == "auto"
                                                            and spec.offers_only(scheduled_execution_only))
    if scheduled:
        return [f"{spec.name}: not isolated: the isolation worker runs co-simulation and model-exchange FMUs, and "
                "this one runs as scheduled execution (in the master process)"]
    spec.isolate = True
    return []


