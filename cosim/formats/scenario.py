"""Scenario files (TOML): components, connections, experiment, output and events.

Paths are relative to the file that names them. A component config is a TOML file with the keys of a
``[components.X]`` table; the scenario's values override the config's (``parameters`` merge key by key).
"""
from __future__ import annotations

import importlib
import importlib.util
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.master.algorithm import Experiment
from cosim.core.component import Component
from cosim.core.errors import ConfigError, CosimError, did_you_mean
from cosim.core.loading import load_object
from cosim.core.tomlfile import flatten_dotted, parse_value, read_toml
from cosim.master.manipulators import Event
from cosim.fmi.mapping import parse_map
from cosim.fmi.resolvers import resolve_fmu
from cosim.core.system import System, parse_connection
from cosim.core.variables import BadValue, convert

TOP_KEYS = ("connections", "experiment", "components", "output", "events", "description", "title")
EXPERIMENT_KEYS = ("start", "stop", "step", "algorithm", "order", "input_approximation", "isolate",
                   "strict_fixed_step")
COMPONENT_KEYS = ("fmu", "class", "config", "step_multiplier", "parameters", "input_approximation",
                  "fmi_version", "validate", "description", "interface", "map", "solver", "isolate", "timeout",
                  "source", "columns", "time_column", "interpolation", "repeat", "units")
SOURCE_KEYS = ("columns", "time_column", "interpolation", "repeat", "units")   # options of a `source` component
OUTPUT_KEYS = ("csv", "variables", "every", "precision")
EVENT_KEYS = ("time", "set", "ramp", "duration")
CONNECTION_KEYS = ("from", "to", "gain", "offset")


def _check_keys(table: Any, allowed: tuple[str, ...], where: str) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table, not {type(table).__name__}")
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r}{did_you_mean(key, allowed)}")
    return table


def _expect(value: Any, types: type | tuple[type, ...], where: str, what: str) -> Any:
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise ConfigError(f"{where} must be {what}, not {value!r}")
    if not isinstance(value, types):
        raise ConfigError(f"{where} must be {what}, not {value!r}")
    return value


_flatten = flatten_dotted


@dataclass
class ComponentSpec:
    """One component as a scenario describes it, after merging its config file."""

    name: str
    fmu: Path | str | None = None
    cls: str | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    step_multiplier: int = 1
    input_approximation: str | None = None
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
    set_options: dict[str, "SetOption"] = field(default_factory=dict)   # variable -> its --set, for messages

    def create(self) -> Component:
        """Load the FMU or construct the Python class, then apply the parameters."""
        if self.fmu is not None and self.isolate:
            from cosim.fmi.isolation.proxy import DEFAULT_TIMEOUT, IsolatedFMUComponent

            if self.interface == "model-exchange":
                raise ConfigError(f"{self.where}: isolate = true runs co-simulation FMUs only, not interface = "
                                  "\"model-exchange\"")
            comp: Component = IsolatedFMUComponent(self.name, self.resolve_fmu(), validate=self.validate,
                                                   timeout=self.timeout or DEFAULT_TIMEOUT)
        elif self.fmu is not None:
            from cosim.fmi.model_exchange import open_fmu

            comp = open_fmu(self.name, self.resolve_fmu(), self.interface, self.validate, self.solver)
        elif self.source is not None:
            from cosim.core.data_source import DataSource

            comp = DataSource(self.name, self.resolve_source(), where=self.where, **self.source_options)
        else:
            comp = self._construct()
        if self.map:
            from cosim.fmi.mapping import RenamedComponent

            try:
                comp = RenamedComponent(comp, self.map, self.where)
            except BaseException:
                comp.free()
                raise
        self.apply_parameters(comp)
        return comp

    def resolve_fmu(self) -> Path:
        """The FMU's path: `prefix:name` (builtin:...) through its resolver, else relative to base_dir."""
        return resolve_fmu(self.fmu, self.fmi_version, self.base_dir)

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
            if var.causality not in ("parameter", "input", "structuralParameter") and not (
                    var.causality == "local" and var.variability != "constant"):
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


@dataclass
class Scenario:
    """A parsed scenario: build its system, or run it (cosim.master.execution.run_scenario)."""

    path: Path
    experiment: Experiment
    components: dict[str, ComponentSpec]
    connections: list[dict[str, Any]]
    output: OutputSpec
    events: list[Event]
    order: list[str]
    notes: list[str] = field(default_factory=list)   # what loading decided for the user (e.g. not isolated)

    def csv_path(self) -> Path:
        """Where `cosim run` writes without -o: [output] csv, else results/<name>.csv next to the scenario file."""
        return self.output.csv or self.path.parent / "results" / f"{self.path.stem}.csv"

    def build(self) -> System:
        """Construct every component and check every connection."""
        system = System(order=list(self.order))
        created: list[Component] = []
        try:
            for spec in self.components.values():
                comp = spec.create()
                created.append(comp)
                system.add(comp, spec.step_multiplier, spec.input_approximation)
            for c in self.connections:
                system.connect(c["from"], c["to"], c.get("gain", 1.0), c.get("offset", 0.0), where=c["where"])
            system.stepping_order()
            self.check_output_variables(system)
        except BaseException:
            for comp in created:
                comp.free()
            raise
        return system

    def check_output_variables(self, system: System) -> None:
        """[output] variables against the built system; a typo names the file and the key."""
        if self.output.variables:
            where = f"{self.path}: [output] variables: "
            try:
                system.expand(self.output.variables, where)
            except ConfigError as exc:   # a variable's own error does not say where the name was written
                raise ConfigError(str(exc) if str(exc).startswith(where) else where + str(exc)) from None

    def execution(self, csv: str | Path | None | bool = None, progress: bool = False, keep: bool = True):
        from cosim.master.execution import Execution

        system = self.build()
        target = self.output.csv if csv is None else (None if csv is False else Path(csv))
        try:
            execution = Execution(system, self.experiment, record=self.output.variables, csv=target,
                                  every=self.output.every, events=self.events, progress=progress, keep=keep,
                                  precision=self.output.precision)
            execution.algorithm.notes[:0] = self.notes
            return execution
        except BaseException:
            for comp in system.components:
                comp.free()
            raise


def _component_spec(name: str, table: dict, base_dir: Path, where: str, seen: tuple[Path, ...] = ()) -> ComponentSpec:
    _check_keys(table, COMPONENT_KEYS, where)
    merged: dict[str, Any] = {}
    params: dict[str, Any] = {}
    fmu_dir = cls_dir = base_dir
    if "config" in table:
        cfg_path = Path(_expect(table["config"], str, f"{where}: config", "a path"))
        cfg_path = cfg_path if cfg_path.is_absolute() else (base_dir / cfg_path)
        cfg_path = cfg_path.resolve()
        if cfg_path in seen:
            raise ConfigError(f"{where}: config {str(cfg_path)!r} includes itself")
        base = _component_spec(name, read_toml(cfg_path), cfg_path.parent, str(cfg_path), seen + (cfg_path,))
        params.update(base.parameters)
        merged.update({"step_multiplier": base.step_multiplier, "input_approximation": base.input_approximation,
                       "fmi_version": base.fmi_version, "validate": base.validate,
                       "interface": base.interface, "map": base.map, "solver": base.solver})
        merged.update({k: getattr(base, k) for k in ("isolate", "timeout") if getattr(base, k) is not None})
        if base.fmu is not None:
            merged["fmu"] = base.fmu
        if base.cls is not None:
            merged["class"] = base.cls
        if base.source is not None:
            merged["source"] = base.source
            merged.update(base.source_options)
        fmu_dir = cls_dir = base.base_dir
    if "fmu" in table or "class" in table or "source" in table:
        merged.pop("fmu", None)
        merged.pop("class", None)
        merged.pop("source", None)
        merged.pop("map", None)   # a config's map names the config's FMU
        fmu_dir = cls_dir = base_dir
    for key in ("fmu", "class", "step_multiplier", "input_approximation", "fmi_version", "validate", "interface",
                "solver", "isolate", "timeout", "source", *SOURCE_KEYS):
        if key in table:
            merged[key] = table[key]
    if "parameters" in table:
        params.update(_flatten(_check_keys(table["parameters"], tuple(table["parameters"]), f"{where}: parameters")))
    kinds = [k for k in ("fmu", "class", "source") if k in merged]
    if len(kinds) > 1:
        raise ConfigError(f"{where}: give one of 'fmu', 'class' or 'source', not {' and '.join(repr(k) for k in kinds)}")
    if not kinds:
        if not seen and "config" not in table:
            raise ConfigError(f"{where}: needs 'fmu = \"path/to/model.fmu\"', 'class = \"package.module:Class\"', "
                              "'source = \"data.csv\"' or 'config = \"path/to/config.toml\"'")
        if not seen:
            raise ConfigError(f"{where}: neither the table nor its config gives 'fmu', 'class' or 'source'")
    source = merged.get("source")
    if source is not None:
        _expect(source, str, f"{where}: source", "a path to a CSV or Parquet file")
    for key in SOURCE_KEYS:
        if key in merged and source is None:
            raise ConfigError(f"{where}: {key!r} is an option of a data source (source = \"data.csv\")")
    fmu = merged.get("fmu")
    if fmu is not None:
        _expect(fmu, (str,), f"{where}: fmu", "a path or 'builtin:NAME'")
    cls = merged.get("class")
    if cls is not None:
        _expect(cls, (str,), f"{where}: class", "'package.module:ClassName'")
    mult = merged.get("step_multiplier", 1)
    _expect(mult, int, f"{where}: step_multiplier", "a whole number >= 1")
    fmi_version = str(merged.get("fmi_version", "2.0"))
    if fmi_version in ("2", "3"):
        fmi_version += ".0"
    if fmi_version not in ("2.0", "3.0"):
        raise ConfigError(f"{where}: fmi_version must be \"2.0\" or \"3.0\", not {fmi_version!r}")
    return ComponentSpec(name=name, fmu=fmu, cls=cls, parameters=params, step_multiplier=mult,
                         input_approximation=merged.get("input_approximation"), fmi_version=fmi_version,
                         validate=bool(merged.get("validate", True)),
                         interface=_interface(merged.get("interface", "auto"), where),
                         map={**merged.get("map", {}), **(parse_map(table["map"], where) if "map" in table else {})},
                         solver=dict(_expect(merged.get("solver", {}), dict, f"{where}: solver",
                                             "a table { method = \"LSODA\", rtol = 1e-6 }")),
                         isolate=_isolate(merged, fmu, where), timeout=_timeout(merged, where),
                         source=source, source_options=_source_options(merged, where),
                         base_dir=fmu_dir if fmu is not None else cls_dir, where=where)


def _source_options(merged: dict, where: str) -> dict[str, Any]:
    """The data-source keys, type-checked (cosim.core.data_source checks the values against the file)."""
    kinds = {"columns": ((list, dict), "a list of column names or a table { output = \"column\" }"),
             "time_column": (str, "a column name"), "interpolation": (str, '"hold" or "linear"'),
             "repeat": (bool, "true or false"), "units": (dict, 'a table { output = "unit" }')}
    return {k: _expect(merged[k], kinds[k][0], f"{where}: {k}", kinds[k][1]) for k in SOURCE_KEYS if k in merged}


def _isolate(merged: dict, fmu: Any, where: str) -> bool | None:
    value = merged.get("isolate")
    if value is None:
        return None
    _expect(value, bool, f"{where}: isolate", "true or false")
    if value and fmu is None:
        raise ConfigError(f"{where}: isolate = true runs an FMU in its own process; Python components "
                          "('class') always run in the master process")
    return value


def _timeout(merged: dict, where: str) -> float | None:
    value = merged.get("timeout")
    if value is None:
        return None
    _expect(value, (int, float), f"{where}: timeout", "a positive number of seconds")
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{where}: timeout must be a positive number of seconds, not {value!r}")
    return float(value)


def _interface(value: Any, where: str) -> str:
    from cosim.fmi.model_exchange import INTERFACES

    if value not in INTERFACES:
        raise ConfigError(f"{where}: interface {value!r} is not one of {INTERFACES}{did_you_mean(str(value), INTERFACES)}")
    return value


def _article(word: str) -> str:
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def _check_stop_time(stop_time: float, start: float, step: float | None) -> None:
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


def _drop_late_events(events: list[Event], stop: float, notes: list[str]) -> list[Event]:
    """Events after a --stop-time are not applied (a shorter look at a scenario is not an error); a note says so."""
    late = [ev for ev in events if ev.time > stop]
    if late:
        notes.append(f"--stop-time {stop:g}: dropped {len(late)} event{'s' if len(late) > 1 else ''} scheduled "
                     f"after it ({', '.join(f'{ev.where} at {ev.time:g} s' for ev in late)})")
    return [ev for ev in events if ev.time <= stop]


def load_scenario(path: str | Path, overrides: dict[str, Any] | None = None,
                  stop_time: float | None = None, isolate: bool | None = None) -> Scenario:
    """Parse and check a scenario file; `overrides` maps 'component.variable' to a value.

    `isolate` = True runs every FMU in its own worker process (the CLI's --isolate-all), whatever the
    file says; None leaves it to ``isolate`` in [experiment] and in each component's table.
    """
    path = Path(path)
    if path.suffix.lower() in (".ssp", ".ssd") or (path.is_dir() and (path / "SystemStructure.ssd").is_file()):
        from cosim.formats.ssp_import import load_ssp

        return load_ssp(path, overrides=overrides, stop_time=stop_time, isolate=isolate)
    data = read_toml(path)
    where = str(path)
    notes: list[str] = []   # for Scenario.notes
    _check_keys(data, TOP_KEYS, where)
    base_dir = path.parent
    exp_table = _check_keys(data.get("experiment", {}), EXPERIMENT_KEYS, f"{where}: [experiment]")
    exp_values = {k: exp_table[k] for k in ("start", "stop", "step", "algorithm", "input_approximation")
                  if k in exp_table}
    for k in ("start", "stop", "step"):
        if k in exp_values:
            _expect(exp_values[k], (int, float), f"{where}: [experiment] {k}", "a number of seconds")
            exp_values[k] = float(exp_values[k])
    if "strict_fixed_step" in exp_table:
        exp_values["strict_fixed_step"] = _expect(exp_table["strict_fixed_step"], bool,
                                                  f"{where}: [experiment] strict_fixed_step", "true or false")
    if stop_time is not None:
        _check_stop_time(stop_time, exp_values.get("start", 0.0), exp_values.get("step"))
        exp_values["stop"] = float(stop_time)
    missing = [k for k in ("start", "stop", "step") if k not in exp_values]
    if not missing:
        experiment = Experiment(**exp_values)
        experiment.check(f"{where}: [experiment] ")
    order = exp_table.get("order", [])
    _expect(order, list, f"{where}: [experiment] order", "a list of component names")

    comps_table = data.get("components")
    if not comps_table:
        raise ConfigError(f"{where}: no [components.NAME] table; a scenario needs at least one component")
    _check_keys(comps_table, tuple(comps_table), f"{where}: [components]")
    components = {name: _component_spec(name, table, base_dir, f"{where}: [components.{name}]")
                  for name, table in comps_table.items()}
    isolate_default = _expect(exp_table.get("isolate", False), bool, f"{where}: [experiment] isolate", "true or false")
    isolation_notes: list[str] = []
    for spec in components.values():
        if spec.fmu is not None and (isolate or spec.isolate is None and isolate_default):
            isolation_notes += isolate_if_possible(spec)
        if spec.timeout is not None and not spec.isolate:
            raise ConfigError(f"{spec.where}: timeout only applies to an isolated FMU (isolate = true): a call "
                              "into an FMU in the master process cannot be interrupted")
    for name in order:
        if name not in components:
            raise ConfigError(f"{where}: [experiment] order: unknown component {name!r}{did_you_mean(name, components)}")
    notes: list[str] = []
    if missing:
        exp_values.update(_default_experiment(components, missing, where, notes))
        experiment = Experiment(**exp_values)
        experiment.check(f"{where}: [experiment] (with the FMUs' DefaultExperiment) ")

    connections: list[dict[str, Any]] = []
    raw_conns = data.get("connections", [])
    _expect(raw_conns, list, f"{where}: connections", "a list of \"a.y -> b.u\" strings or {from, to} tables")
    for i, item in enumerate(raw_conns):
        cwhere = f"{where}: connections[{i}]: "
        if isinstance(item, str):
            src, dst = parse_connection(item, cwhere)
            connections.append({"from": src, "to": dst, "where": cwhere})
        elif isinstance(item, dict):
            _check_keys(item, CONNECTION_KEYS, cwhere.rstrip(": "))
            if "from" not in item or "to" not in item:
                raise ConfigError(f"{cwhere}a connection table needs 'from' and 'to'")
            conn = {"from": item["from"], "to": item["to"], "where": cwhere}
            for k in ("gain", "offset"):
                if k in item:
                    conn[k] = float(_expect(item[k], (int, float), f"{cwhere}{k}", "a number"))
            connections.append(conn)
        else:
            raise ConfigError(f"{cwhere}must be \"a.y -> b.u\" or {{ from = \"a.y\", to = \"b.u\", gain = 1.0 }}")

    out_table = _check_keys(data.get("output", {}), OUTPUT_KEYS, f"{where}: [output]")
    csv = out_table.get("csv")
    if csv is not None:
        _expect(csv, str, f"{where}: [output] csv", "a path")
        csv = Path(csv) if Path(csv).is_absolute() else base_dir / csv
    variables = out_table.get("variables")
    if variables is not None:
        _expect(variables, list, f"{where}: [output] variables", "a list of 'component.variable' patterns")
    every = out_table.get("every", 1)
    _expect(every, int, f"{where}: [output] every", "a whole number >= 1")
    if every < 1:
        raise ConfigError(f"{where}: [output] every must be >= 1, not {every!r}")
    precision = out_table.get("precision", 12)
    _expect(precision, int, f"{where}: [output] precision", "a whole number of significant digits")
    output = OutputSpec(csv=csv, variables=variables, every=every, precision=precision)

    events: list[Event] = []
    raw_events = data.get("events", [])
    _expect(raw_events, list, f"{where}: events", "an array of tables ([[events]])")
    for i, ev in enumerate(raw_events):
        ewhere = f"{where}: events[{i}]"
        _check_keys(ev, EVENT_KEYS, ewhere)
        if "time" not in ev:
            raise ConfigError(f"{ewhere}: needs 'time'")
        if ("set" in ev) == ("ramp" in ev):
            raise ConfigError(f"{ewhere}: give exactly one of 'set = {{...}}' or 'ramp = {{...}}' (with 'duration')")
        if "ramp" in ev and "duration" not in ev:
            raise ConfigError(f"{ewhere}: a ramp needs 'duration' (s)")
        values = _flatten(_check_keys(ev.get("set", ev.get("ramp")), tuple(ev.get("set", ev.get("ramp"))), ewhere))
        duration = float(ev.get("duration", 0.0)) if "ramp" in ev else 0.0
        events.append(Event(time=float(_expect(ev["time"], (int, float), f"{ewhere}: time", "a number")),
                            values=values, duration=duration, where=ewhere))
    if stop_time is not None:
        events = _drop_late_events(events, float(stop_time), notes)

    apply_overrides(components, overrides)
    return Scenario(path=path, experiment=experiment, components=components, connections=connections,
                    output=output, events=events, order=list(order), notes=notes + isolation_notes)


def _default_experiment(components: dict[str, ComponentSpec], missing: list[str], where: str,
                        notes: list[str]) -> dict[str, float]:
    """start, stop and step not given in [experiment], from the FMUs' DefaultExperiment (FMPy's rule).

    When FMUs disagree: the latest stopTime, the smallest stepSize (start times must agree). start is 0
    when no FMU gives one; a missing stop or step that no FMU gives is an error.
    """
    import fmpy

    attrs = {"start": "startTime", "stop": "stopTime", "step": "stepSize"}
    given: dict[str, dict[str, float]] = {k: {} for k in missing}
    for name, spec in components.items():
        if spec.fmu is None:
            continue
        try:
            de = fmpy.read_model_description(str(spec.resolve_fmu()), validate=False).defaultExperiment
        except Exception:
            continue   # an FMU that cannot be read is reported when it is loaded
        for k in missing:
            value = getattr(de, attrs[k], None) if de is not None else None
            if value not in (None, ""):
                given[k][name] = float(value)
    out: dict[str, float] = {}
    for k in missing:
        values = given[k]
        if not values:
            if k == "start":
                out[k] = 0.0
                continue
            raise ConfigError(f"{where}: [experiment] has no {k} and no FMU's DefaultExperiment gives a "
                              f"{attrs[k]}: set [experiment] {k} = ... (seconds)")
        if k == "start" and len(set(values.values())) > 1:
            raise ConfigError(f"{where}: [experiment] has no start and the FMUs' DefaultExperiments disagree ("
                              + ", ".join(f"{n}: {v:g} s" for n, v in values.items()) + "): set [experiment] start")
        out[k] = max(values.values()) if k == "stop" else min(values.values())
        source = [n for n, v in values.items() if v == out[k]]
        notes.append(f"experiment: {k} = {out[k]:g} s from the DefaultExperiment of {', '.join(source)} "
                     f"([experiment] does not give it)")
    return out


@dataclass(frozen=True)
class SetOption:
    """One --set COMP.VAR=TEXT: the value parsed from TEXT, kept with the option for messages."""

    option: str     # "controller.c=4000", as given
    text: str       # "4000"
    value: Any      # 4000


def apply_overrides(components: dict[str, ComponentSpec], overrides: dict[str, Any] | None) -> None:
    """Put 'component.variable' -> value (a SetOption from the command line, or a plain value) into the
    components' parameters; the values are checked against their variables when the components are built."""
    for key, value in (overrides or {}).items():
        option = value if isinstance(value, SetOption) else None
        comp, dot, var = key.partition(".")
        if not dot or not comp or not var:
            raise ConfigError(_malformed_set(option.option if option else key))
        if comp not in components:
            raise ConfigError(f"--set {option.option if option else key}: unknown component {comp!r}"
                              f"{did_you_mean(comp, components)}")
        components[comp].parameters[var] = option.value if option else value
        if option:
            components[comp].set_options[var] = option


def _malformed_set(pair: str, form: str = "component.variable=value") -> str:
    return f"--set {pair}: malformed; it must read {form} (e.g. --set controller.c=4000)"


def parse_set(pairs: list[str] | None, form: str = "component.variable=value") -> dict[str, SetOption]:
    """--set options (repeatable) by key; TEXT is TOML (1e-3, true, "text"), a bare word is a string."""
    result = {}
    for pair in pairs or []:
        key, eq, text = pair.partition("=")
        key, text = key.strip(), text.strip()
        if not eq or not key or ("." in form and not all(key.partition(".")[::2])):
            raise ConfigError(_malformed_set(pair, form))
        result[key] = SetOption(f"{key}={text}", text, parse_value(text))
    return result


def isolate_if_possible(spec: ComponentSpec) -> list[str]:
    """Isolate the FMU of `spec` (--isolate-all, [experiment] isolate) unless it runs as model exchange,
    which is integrated in the master process; then a note says so and the FMU stays in-process."""
    me = spec.interface == "model-exchange"
    if spec.interface == "auto":
        from cosim.fmi.model_exchange import model_exchange_only

        path = spec.resolve_fmu()
        try:
            me = path.is_file() and model_exchange_only(path)
        except Exception:
            me = False
    if me:
        spec.isolate = False
        return [f"{spec.name} is not isolated: a model-exchange FMU is integrated in the master process"]
    spec.isolate = True
    return []


