"""Scenario files (TOML): components, connections, experiment, output and events, read into a Scenario.

Paths are relative to the file that names them. A component config is a TOML file with the keys of a
``[components.X]`` table; the scenario's values override the config's (``parameters`` merge key by key)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from cosim.core.coupling_settings import Coupling
from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.experiment import Experiment
from cosim.core.step_control_settings import StepControl
from cosim.core.system import check_component_name, parse_connection
from cosim.core.tomlfile import flatten_dotted, read_toml
from cosim.fmi.archive import check_archive, check_container
from cosim.fmi.mapping import parse_map
from cosim.formats.overrides import apply_overrides
from cosim.formats.scenario import (ComponentSpec, OutputSpec, Scenario, check_interface, check_stop_time,
                                    isolate_if_possible, parse_ticks)
from cosim.formats.variants import choose_variants, compiled_key
from cosim.master.manipulators import Event
from cosim.master.csv_format import check_precision

TOP_KEYS = ("connections", "experiment", "components", "output", "events", "description", "title")
EXPERIMENT_KEYS = ("start", "stop", "step", "algorithm", "order", "input_approximation", "isolate", "strict_fixed_step",
                   "coupling", "step_control", "real_time", "native", "event_mode", "compiled_components")
COUPLING_KEYS = ("iterate", "max_iterations", "tolerance", "acceleration", "on_nonconvergence")
STEP_CONTROL_KEYS = ("tolerance", "min_step", "max_step", "method", "bonds")
COMPONENT_KEYS = ("fmu", "class", "config", "step_multiplier", "parameters", "input_approximation",
                  "fmi_version", "validate", "description", "interface", "map", "solver", "isolate", "timeout",
                  "source", "columns", "time_column", "interpolation", "repeat", "units", "event_mode", "compiled",
                  "ticks")
SOURCE_KEYS = ("columns", "time_column", "interpolation", "repeat", "units")   # options of a `source` component
OUTPUT_KEYS = ("csv", "variables", "every", "precision", "fmi_log", "events")
EVENT_KEYS = ("time", "set", "ramp", "duration")
CONNECTION_KEYS = ("from", "to", "gain", "offset")


def _check_keys(table: Any, allowed: tuple[str, ...] | None, where: str) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table, not {type(table).__name__}")
    for key in table:
        if allowed is not None and key not in allowed:
            raise ConfigError(f"{where}: unknown key {key!r}{did_you_mean(key, allowed)}")
    return table


def _expect(value: Any, types: type | tuple[type, ...], where: str, what: str) -> Any:
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise ConfigError(f"{where} must be {what}, not {value!r}")
    if not isinstance(value, types):
        raise ConfigError(f"{where} must be {what}, not {value!r}")
    return value


def _component_spec(name: str, table: dict, base_dir: Path, where: str, seen: tuple[Path, ...] = ()) -> ComponentSpec:
    _check_keys(table, COMPONENT_KEYS, where)
    merged, params, fmu_dir, configs = _config_chain(name, table, base_dir, where, seen)
    cls_dir = fmu_dir
    if "fmu" in table or "class" in table or "source" in table:
        merged.pop("fmu", None)
        merged.pop("class", None)
        merged.pop("source", None)
        merged.pop("map", None)   # a config's map names the config's FMU
        fmu_dir = cls_dir = base_dir
    for key in ("fmu", "class", "step_multiplier", "input_approximation", "fmi_version", "validate", "interface",
                "solver", "isolate", "timeout", "source", "event_mode", "compiled", "ticks", *SOURCE_KEYS):
        if key in table:
            merged[key] = table[key]
    if "parameters" in table:
        params.update(flatten_dotted(_check_keys(table["parameters"], None, f"{where}: parameters")))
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
                         event_mode=_expect(merged["event_mode"], bool, f"{where}: event_mode", "true or false")
                         if "event_mode" in merged else None,
                         validate=_expect(merged.get("validate", True), bool, f"{where}: validate", "true or false"),
                         interface=check_interface(merged.get("interface", "auto"), where),
                         map={**merged.get("map", {}), **(parse_map(table["map"], where) if "map" in table else {})},
                         solver=dict(_expect(merged.get("solver", {}), dict, f"{where}: solver",
                                             "a table { method = \"LSODA\", rtol = 1e-6 }")),
                         isolate=_isolate(merged, fmu, where), timeout=_timeout(merged, where), source=source,
                         source_options=_source_options(merged, where), configs=configs, where=where,
                         base_dir=fmu_dir if fmu is not None else cls_dir,
                         compiled=compiled_key(merged.get("compiled"), cls is not None, f"{where}: compiled"),
                         ticks=parse_ticks(merged.get("ticks", {}), f"{where}: ticks"))


def _config_chain(name: str, table: dict, base_dir: Path, where: str,
                  seen: tuple[Path, ...]) -> tuple[dict[str, Any], dict[str, Any], Path, tuple[Path, ...]]:
    """The keys and parameters the table's `config` file gives (itself read as a component table, so configs
    may include configs), the folder its paths are relative to and the config files read;
    ({}, {}, base_dir, ()) without a config."""
    merged: dict[str, Any] = {}
    params: dict[str, Any] = {}
    if "config" not in table:
        return merged, params, base_dir, ()
    cfg_path = Path(_expect(table["config"], str, f"{where}: config", "a path"))
    cfg_path = (cfg_path if cfg_path.is_absolute() else base_dir / cfg_path).resolve()
    if cfg_path in seen:
        raise ConfigError(f"{where}: config {str(cfg_path)!r} includes itself")
    base = _component_spec(name, read_toml(cfg_path), cfg_path.parent, str(cfg_path), seen + (cfg_path,))
    params.update(base.parameters)
    merged.update({"step_multiplier": base.step_multiplier, "input_approximation": base.input_approximation,
                   "fmi_version": base.fmi_version, "validate": base.validate,
                   "interface": base.interface, "map": base.map, "solver": base.solver})
    merged.update({k: getattr(base, k) for k in ("isolate", "timeout", "event_mode", "compiled")
                   if getattr(base, k) is not None})
    merged.update({k: v for k, v in (("fmu", base.fmu), ("class", base.cls)) if v is not None})
    if base.ticks:
        merged["ticks"] = base.ticks
    if base.source is not None:
        merged["source"] = base.source
        merged.update(base.source_options)
    return merged, params, base.base_dir, (cfg_path, *base.configs)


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


def _drop_late_events(events: list[Event], stop: float, notes: list[str]) -> list[Event]:
    """Events after a --stop-time are not applied (a shorter look at a scenario is not an error); a note says so."""
    late = [ev for ev in events if ev.time > stop]
    if late:
        notes.append(f"--stop-time {stop:g}: dropped {len(late)} event{'s' if len(late) > 1 else ''} scheduled "
                     f"after it ({', '.join(f'{ev.where} at {ev.time:g} s' for ev in late)})")
    return [ev for ev in events if ev.time <= stop]


def _default_experiment(components: dict[str, ComponentSpec], missing: list[str], where: str,
                        notes: list[str]) -> dict[str, float]:
    """start, stop and step not given in [experiment], from the FMUs' DefaultExperiment (FMPy's rule).

    When FMUs disagree: the latest stopTime, the smallest stepSize (start times must agree). start is 0
    when no FMU gives one; a missing stop or step that no FMU gives is an error.
    """
    attrs = {"start": "startTime", "stop": "stopTime", "step": "stepSize"}
    given: dict[str, dict[str, float]] = {k: {} for k in missing}
    for name, spec in ((n, s) for n, s in components.items() if s.fmu is not None):
        import fmpy     # here, not above: a scenario of Python components only does not load FMPy

        if not spec.resolve_fmu().exists():
            check_archive(spec.resolve_fmu(), name)     # a missing FMU is reported as such, not as a missing stop
        try:
            check_container(spec.resolve_fmu())   # never read a FIFO, a device or a zip bomb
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


def load_toml(path: str | Path, overrides: dict[str, Any] | None = None,
              stop_time: float | None = None, isolate: bool | None = None, compiled: bool | None = None) -> Scenario:
    """Parse and check a TOML scenario file; `overrides` maps 'component.variable' to a value.

    `isolate` = True runs every FMU in its own worker process (the CLI's --isolate-all), whatever the file says;
    None leaves it to ``isolate`` in [experiment] and in each component's table; `compiled` likewise (the variant of
    every Python component, cosim.formats.variants)."""
    path = Path(path)
    data = read_toml(path)
    where = str(path)
    _check_keys(data, TOP_KEYS, where)
    exp_table = _check_keys(data.get("experiment", {}), EXPERIMENT_KEYS, f"{where}: [experiment]")
    exp_values = _experiment_values(exp_table, where, stop_time)
    order = _expect(exp_table.get("order", []), list, f"{where}: [experiment] order", "a list of component names")
    components = _components(data.get("components"), path.parent, where)
    choose_variants(components, compiled_key(exp_table.get("compiled_components"), True,
                                             f"{where}: [experiment] compiled_components"), compiled)
    isolation_notes = _isolation(components, exp_table, isolate, where)
    for name in order:
        if not isinstance(name, str) or name not in components:
            raise ConfigError(f"{where}: [experiment] order: unknown component {name!r}"
                              f"{did_you_mean(str(name), components)}")
    notes: list[str] = []
    missing = [k for k in ("start", "stop", "step") if k not in exp_values]
    if missing:
        exp_values.update(_default_experiment(components, missing, where, notes))
    experiment = Experiment(**exp_values)
    experiment.check(f"{where}: [experiment] " + ("(with the FMUs' DefaultExperiment) " if missing else ""))
    events = _events(data.get("events", []), where)
    if stop_time is not None:
        events = _drop_late_events(events, float(stop_time), notes)
    apply_overrides(components, overrides)
    return Scenario(path=path, experiment=experiment, components=components,
                    connections=_connections(data.get("connections", []), where),
                    output=_output(data.get("output", {}), path.parent, where), events=events, order=list(order),
                    notes=notes + isolation_notes)


def _experiment_values(exp_table: dict, where: str, stop_time: float | None) -> dict[str, Any]:
    """[experiment] start, stop, step, algorithm, ... checked (a --stop-time replaces stop); an experiment given
    whole is checked here, before any FMU is read."""
    exp_values = {k: exp_table[k] for k in ("start", "stop", "step", "algorithm", "input_approximation")
                  if k in exp_table}
    for k in ("start", "stop", "step"):
        if k in exp_values:
            _expect(exp_values[k], (int, float), f"{where}: [experiment] {k}", "a number of seconds")
            exp_values[k] = float(exp_values[k])
    exp_values.update({k: _expect(exp_table[k], bool, f"{where}: [experiment] {k}", "true or false")
                       for k in ("strict_fixed_step", "event_mode", "native") if k in exp_table})
    if "coupling" in exp_table:
        exp_values["coupling"] = _coupling(exp_table["coupling"], f"{where}: [experiment.coupling]")
    if "step_control" in exp_table:
        exp_values["step_control"] = _step_control(exp_table["step_control"], f"{where}: [experiment.step_control]")
    if "real_time" in exp_table:
        exp_values["real_time"] = float(_expect(exp_table["real_time"], (int, float), f"{where}: [experiment] real_time",
                                                "a positive factor (1.0 = real time, 2.0 = twice as fast)"))
    if stop_time is not None:
        check_stop_time(stop_time, exp_values.get("start", 0.0), exp_values.get("step"))
        exp_values["stop"] = float(stop_time)
    if all(k in exp_values for k in ("start", "stop", "step")):
        Experiment(**exp_values).check(f"{where}: [experiment] ")
    return exp_values


def _coupling(table: Any, where: str) -> Coupling:
    """[experiment.coupling]: the keys checked by name and type, the values by Coupling.check."""
    _check_keys(table, COUPLING_KEYS, where)
    types = {"iterate": (bool, "true or false"), "max_iterations": (int, "a whole number >= 1"),
             "tolerance": ((int, float), "a positive number"), "acceleration": (str, "'none', 'aitken' or 'iqn-ils'"),
             "on_nonconvergence": (str, "'fail' or 'warn'")}
    for key, value in table.items():
        _expect(value, types[key][0], f"{where} {key}", types[key][1])
    coupling = Coupling(**{k: float(v) if k == "tolerance" else v for k, v in table.items()})
    coupling.check(f"{where} ")
    return coupling


def _step_control(table: Any, where: str) -> StepControl:
    """[experiment.step_control]: tolerance, min_step, max_step, method and bonds, checked."""
    _check_keys(table, STEP_CONTROL_KEYS, where)
    values: dict[str, Any] = {}
    for key in ("tolerance", "min_step", "max_step"):
        if key in table:
            values[key] = float(_expect(table[key], (int, float), f"{where} {key}", "a positive number"))
    if "method" in table:
        values["method"] = _expect(table["method"], str, f"{where} method", "\"error\" or \"energy\"")
    if "bonds" in table:
        bonds = _expect(table["bonds"], list, f"{where} bonds", 'a list of pairs [["a.effort", "b.flow"], ...]')
        values["bonds"] = tuple(tuple(b) if isinstance(b, list) else b for b in bonds)
    control = StepControl(**values)
    control.check(f"{where} ")
    return control


def _components(comps_table: Any, base_dir: Path, where: str) -> dict[str, ComponentSpec]:
    if not comps_table:
        raise ConfigError(f"{where}: no [components.NAME] table; a scenario needs at least one component")
    _check_keys(comps_table, None, f"{where}: [components]")
    for name in comps_table:
        check_component_name(name, f"{where}: [components]: ")
    return {name: _component_spec(name, table, base_dir, f"{where}: [components.{name}]")
            for name, table in comps_table.items()}


def _isolation(components: dict[str, ComponentSpec], exp_table: dict, isolate: bool | None, where: str) -> list[str]:
    """Which FMUs run isolated ([experiment] isolate, the component's own isolate, --isolate-all); the notes."""
    isolate_default = _expect(exp_table.get("isolate", False), bool, f"{where}: [experiment] isolate", "true or false")
    notes: list[str] = []
    for spec in components.values():
        if spec.fmu is not None and (isolate or spec.isolate is None and isolate_default):
            notes += isolate_if_possible(spec)
        if spec.timeout is not None and not spec.isolate:
            raise ConfigError(f"{spec.where}: timeout only applies to an isolated FMU (isolate = true): a call "
                              "into an FMU in the master process cannot be interrupted")
    return notes


def _connections(raw_conns: Any, where: str) -> list[dict[str, Any]]:
    connections: list[dict[str, Any]] = []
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
    return connections


def _output(table: Any, base_dir: Path, where: str) -> OutputSpec:
    out_table = _check_keys(table, OUTPUT_KEYS, f"{where}: [output]")
    csv = out_table.get("csv")
    if csv is not None:
        _expect(csv, str, f"{where}: [output] csv", "a path")
        csv = Path(csv) if Path(csv).is_absolute() else base_dir / csv
    variables = _expect(out_table.get("variables", []), list, f"{where}: [output] variables",
                        "a list of 'component.variable' patterns") or None
    every = _expect(out_table.get("every", 1), int, f"{where}: [output] every", "a whole number >= 1")
    if every < 1:
        raise ConfigError(f"{where}: [output] every must be >= 1, not {every!r}")
    fmi_log, events = (_expect(out_table.get(k, False), bool, f"{where}: [output] {k}", "true or false")
                       for k in ("fmi_log", "events"))
    precision = check_precision(out_table.get("precision", 12), f"{where}: [output] precision")
    return OutputSpec(csv=csv, variables=variables, every=every, precision=precision, fmi_log=fmi_log, events=events)


def _events(raw_events: Any, where: str) -> list[Event]:
    events: list[Event] = []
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
        table = ev.get("set", ev.get("ramp"))
        values = flatten_dotted(_check_keys(table, None, ewhere))
        duration = float(ev.get("duration", 0.0)) if "ramp" in ev else 0.0
        events.append(Event(time=float(_expect(ev["time"], (int, float), f"{ewhere}: time", "a number")),
                            values=values, duration=duration, where=ewhere))
    return events
