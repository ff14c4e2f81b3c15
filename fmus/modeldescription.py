"""Read a model folder's model.toml and generate what the FMU needs from it.

From one `ModelSpec` this module writes the C header `model_variables.h` (the `Model` struct and
the value-reference tables the glue uses), the FMI 2.0 and 3.0 modelDescription.xml and the
FMI 3.0 sources/buildDescription.xml. Keeping all three generated from the same spec is what
guarantees that the binary and the XML agree on value references, types and states.
"""
from __future__ import annotations

import hashlib
import re
import tomllib
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from cosim.core.errors import ConfigError, did_you_mean

TYPE_ALIASES = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer",
                "Boolean": "Boolean", "Clock": "Clock"}
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Clock": "Clock"}
C_TYPES = {"Real": "double", "Integer": "int", "Boolean": "bool", "Clock": "bool"}
INTERVAL_VARIABILITIES = ("constant", "fixed", "calculated", "tunable", "changing", "countdown", "triggered")
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
RESERVED = ("time", "n_substeps", "max_substep", "message", "terminate", "next_event_time", "step_event")
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile "
    "while bool true false".split())
TOP_KEYS = {"model", "experiment", "variables"}
EXPERIMENT_KEYS = {"start", "stop", "step"}
MODEL_KEYS = {"name", "description", "n_substeps", "max_substep", "step_hook", "derivatives_use_outputs",
              "events", "co_simulation_events", "scheduled_execution", "directional_derivatives"}
VARIABLE_KEYS = {"name", "valueReference", "causality", "variability", "type", "unit", "start",
                 "description", "min", "max", "initial", "derivative_of", "depends_on", "c_name",
                 "event_indicator", "interval_variability", "interval", "shift", "priority", "clocks"}
GENERATION_TOOL = "cosim fmus builder"


@dataclass
class VariableSpec:
    """One scalar variable as declared in model.toml (plus the glue's own variables)."""

    name: str
    vr: int
    type: str = "Real"
    causality: str = "local"
    variability: str = "continuous"
    initial: str | None = None
    unit: str = ""
    start: Any = None
    description: str = ""
    min: float | None = None
    max: float | None = None
    c_name: str = ""
    derivative_of: str | None = None
    depends_on: list[str] | None = None
    event_indicator: bool = False   # model exchange: a state event where this Real crosses zero
    interval_variability: str | None = None   # a Clock's intervalVariability
    interval: float | None = None   # a Clock's intervalDecimal (the period of a periodic input clock)
    shift: float | None = None      # a Clock's shiftDecimal
    priority: int | None = None     # a Clock's priority
    clocks: list[str] | None = None   # a clocked variable: the clocks it belongs to
    glue: bool = False          # declared by the glue (time, n_substeps, max_substep), not model.c


@dataclass
class ModelSpec:
    """Everything model.toml says about a model, validated."""

    name: str
    description: str
    source_dir: Path
    variables: list[VariableSpec]
    start_time: float = 0.0
    stop_time: float = 1.0
    step_size: float = 0.01
    n_substeps: int = 1
    max_substep: float = 0.0
    step_hook: bool = False
    derivatives_use_outputs: bool = True   # false: RK4 stages skip model_outputs (it feeds no derivative)
    events: bool = False        # model.c defines model_event (model exchange, and FMI 3.0 co-simulation if:)
    co_simulation_events: bool = False   # FMI 3.0 co-simulation with event mode, early return, intermediate update
    scheduled_execution: bool = False    # FMI 3.0 scheduled execution too: model_event is the partition of a clock
    directional_derivatives: bool = False   # model.c defines model_directional
    token: str = ""

    @property
    def by_name(self) -> dict[str, VariableSpec]:
        return {v.name: v for v in self.variables}

    @property
    def states(self) -> list[tuple[VariableSpec, VariableSpec]]:
        """(state, derivative) pairs in declaration order of the derivatives."""
        by_name = self.by_name
        return [(by_name[v.derivative_of], v) for v in self.variables if v.derivative_of]

    @property
    def model_exchange(self) -> bool:
        return not self.step_hook

    @property
    def co_simulation(self) -> bool:
        """FMI 2.0: a model with events is model exchange only (the FMI 2.0 glue's RK4 does not handle events)."""
        return not self.has_events

    @property
    def co_simulation_3(self) -> bool:
        """FMI 3.0: also a model with events that asks for co-simulation (the glue localises its events)."""
        return self.co_simulation or self.co_simulation_events

    @property
    def event_indicators(self) -> list[VariableSpec]:
        return [v for v in self.variables if v.event_indicator]

    @property
    def clock_variables(self) -> list[VariableSpec]:
        return [v for v in self.variables if v.type == "Clock"]

    @property
    def has_events(self) -> bool:
        return self.events or bool(self.event_indicators)

    def index_fmi2(self, name: str) -> int:
        """1-based position in ModelVariables (FMI 2.0 references variables by index)."""
        return 1 + [v.name for v in self.variables].index(name)


def c_identifier(name: str) -> str:
    """The C field name for a variable name: 'der(x)' -> 'der_x', 'a.b' -> 'a_b'."""
    ident = re.sub(r"[^A-Za-z0-9_]+", "_", name).rstrip("_")
    if not ident or ident[0].isdigit():
        ident = "v_" + ident
    return ident


def load_model(source_dir: Path) -> ModelSpec:
    """Parse and validate `source_dir/model.toml`; ConfigError says what is wrong and where."""
    source_dir = Path(source_dir)
    toml_path = source_dir / "model.toml"
    if not toml_path.is_file():
        raise ConfigError(f"{source_dir}: no model.toml (a model folder holds model.toml and model.c)")
    try:
        data = tomllib.loads(toml_path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{toml_path}: {e}") from None
    where = str(toml_path)
    for table, allowed in (("", TOP_KEYS), ("experiment", EXPERIMENT_KEYS)):
        for key in (data.get(table, {}) if table else data):
            if key not in allowed:
                section = f"[{table}]" if table else "the top level"
                raise ConfigError(f"{where}: unknown key {key!r} at {section}{did_you_mean(key, allowed)}")
    model = data.get("model", {})
    for key in model:
        if key not in MODEL_KEYS:
            raise ConfigError(f"{where}: unknown key {key!r} in [model]{did_you_mean(key, MODEL_KEYS)}")
    name = model.get("name", source_dir.name)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ConfigError(f"{where}: model name {name!r} must be a C identifier (it is the modelIdentifier)")
    experiment = data.get("experiment", {})
    spec = ModelSpec(
        name=name, description=model.get("description", ""), source_dir=source_dir, variables=[],
        start_time=float(experiment.get("start", 0.0)), stop_time=float(experiment.get("stop", 1.0)),
        step_size=float(experiment.get("step", 0.01)), n_substeps=int(model.get("n_substeps", 1)),
        max_substep=float(model.get("max_substep", 0.0)), step_hook=bool(model.get("step_hook", False)),
        derivatives_use_outputs=bool(model.get("derivatives_use_outputs", True)),
        events=bool(model.get("events", False)),
        co_simulation_events=bool(model.get("co_simulation_events", False)),
        scheduled_execution=bool(model.get("scheduled_execution", False)),
        directional_derivatives=bool(model.get("directional_derivatives", False)))
    if spec.n_substeps < 1:
        raise ConfigError(f"{where}: n_substeps must be >= 1, not {spec.n_substeps}")
    if spec.max_substep < 0:
        raise ConfigError(f"{where}: max_substep must be >= 0 (0 = no limit), not {spec.max_substep}")

    declared = data.get("variables", [])
    if not declared:
        raise ConfigError(f"{where}: no [[variables]]")
    used_vrs = {int(v["valueReference"]) for v in declared if "valueReference" in v}
    next_vr = 1
    for raw in declared:
        unknown = set(raw) - VARIABLE_KEYS
        if unknown:
            key = sorted(unknown)[0]
            raise ConfigError(f"{where}: variable {raw.get('name')!r} has unknown key {key!r}"
                              f"{did_you_mean(key, VARIABLE_KEYS)}")
        if "name" not in raw:
            raise ConfigError(f"{where}: a [[variables]] entry has no name")
        if "valueReference" in raw:
            vr = int(raw["valueReference"])
        else:
            while next_vr in used_vrs:
                next_vr += 1
            vr = next_vr
            used_vrs.add(vr)
        spec.variables.append(_variable(raw, vr, where))
    _add_glue_variables(spec)
    _check(spec, where)
    spec.token = _token(spec)
    return spec


def _variable(raw: dict, vr: int, where: str) -> VariableSpec:
    name = raw["name"]
    type_ = TYPE_ALIASES.get(raw.get("type", "Real"))
    if type_ is None:
        raise ConfigError(f"{where}: variable {name!r}: type {raw['type']!r} is not one of "
                          f"{sorted(TYPE_ALIASES)}")
    causality = raw.get("causality", "local")
    if causality not in CAUSALITIES:
        raise ConfigError(f"{where}: variable {name!r}: causality {causality!r} is not one of {CAUSALITIES}"
                          f"{did_you_mean(causality, CAUSALITIES)}")
    if type_ == "Clock":
        return _clock(raw, vr, where)
    if causality in ("parameter", "calculatedParameter"):
        variability = raw.get("variability", "fixed")
    else:
        variability = raw.get("variability", "continuous" if type_ == "Real" else "discrete")
    start = _typed_start(raw.get("start"), type_, name, where)
    initial = raw.get("initial")
    if initial is None and causality in ("output", "local"):
        initial = "exact" if start is not None else "calculated"
    elif initial is None and causality == "calculatedParameter":
        initial = "calculated"
    if initial == "calculated" and start is not None:
        raise ConfigError(f"{where}: variable {name!r} is calculated (initial='calculated') but has a start value")
    if causality in ("parameter", "input") and start is None:
        raise ConfigError(f"{where}: {causality} {name!r} needs a start value")
    depends_on = raw.get("depends_on")
    return VariableSpec(name=name, vr=vr, type=type_, causality=causality, variability=variability,
                        initial=initial, unit=raw.get("unit", ""), start=start,
                        description=raw.get("description", ""), min=raw.get("min"), max=raw.get("max"),
                        c_name=raw.get("c_name") or c_identifier(name), derivative_of=raw.get("derivative_of"),
                        depends_on=list(depends_on) if depends_on is not None else None,
                        event_indicator=bool(raw.get("event_indicator", False)),
                        clocks=list(raw["clocks"]) if "clocks" in raw else None)


def _clock(raw: dict, vr: int, where: str) -> VariableSpec:
    """A Clock (FMI 3.0 co-simulation in event mode): an input or output, active at the instants it ticks."""
    name = raw["name"]
    causality, variability = raw.get("causality"), raw.get("interval_variability")
    if causality not in ("input", "output"):
        raise ConfigError(f"{where}: clock {name!r} must have causality input or output, not {causality!r}")
    if variability not in INTERVAL_VARIABILITIES:
        raise ConfigError(f"{where}: clock {name!r} needs interval_variability, one of {INTERVAL_VARIABILITIES}"
                          f"{did_you_mean(str(variability), INTERVAL_VARIABILITIES)}")
    for key in ("start", "initial", "unit", "min", "max", "derivative_of", "event_indicator", "clocks"):
        if key in raw:
            raise ConfigError(f"{where}: clock {name!r} cannot have {key!r}")
    return VariableSpec(name=name, vr=vr, type="Clock", causality=causality, variability="discrete",
                        description=raw.get("description", ""), c_name=raw.get("c_name") or c_identifier(name),
                        interval_variability=variability, interval=raw.get("interval"), shift=raw.get("shift"),
                        priority=raw.get("priority"), depends_on=[] if causality == "output" else None)


def _typed_start(start: Any, type_: str, name: str, where: str) -> Any:
    """The start value converted to the variable's type; ConfigError when it does not fit."""
    if start is None:
        return None
    ok = {"Real": isinstance(start, (int, float)) and not isinstance(start, bool),
          "Integer": isinstance(start, int) and not isinstance(start, bool),
          "Boolean": isinstance(start, bool)}[type_]
    if not ok:
        raise ConfigError(f"{where}: start value {start!r} of {name!r} is not of type {type_}")
    return float(start) if type_ == "Real" else start


def _add_glue_variables(spec: ModelSpec) -> None:
    top = max(v.vr for v in spec.variables)
    spec.variables.insert(0, VariableSpec(name="time", vr=0, causality="independent", c_name="time",
                                          unit="s", description="Simulation time", glue=True))
    spec.variables.append(VariableSpec(
        name="n_substeps", vr=top + 1, type="Integer", causality="parameter", variability="tunable",
        start=spec.n_substeps, min=1, c_name="n_substeps", glue=True,
        description="Co-simulation: minimum number of RK4 sub-steps per communication step"))
    spec.variables.append(VariableSpec(
        name="max_substep", vr=top + 2, causality="parameter", variability="tunable", unit="s",
        start=spec.max_substep, min=0.0, c_name="max_substep", glue=True,
        description="Co-simulation: largest RK4 sub-step (0 = no limit)"))


def _check(spec: ModelSpec, where: str) -> None:
    names: set[str] = set()
    c_names: set[str] = set()
    vrs: dict[int, str] = {}
    for v in spec.variables:
        if not v.glue and (v.name in RESERVED or v.c_name in RESERVED):
            raise ConfigError(f"{where}: variable name {v.name!r} is reserved ({', '.join(RESERVED)})")
        if v.name in names:
            raise ConfigError(f"{where}: variable {v.name!r} declared twice")
        if v.c_name in c_names:
            raise ConfigError(f"{where}: variables map to the same C name {v.c_name!r}; give one a c_name")
        if v.vr in vrs:
            raise ConfigError(f"{where}: {v.name!r} and {vrs[v.vr]!r} share valueReference {v.vr}")
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", v.c_name) or v.c_name in C_KEYWORDS:
            raise ConfigError(f"{where}: C field name {v.c_name!r} of {v.name!r} is not a usable C identifier;"
                              " give the variable a c_name")
        names.add(v.name)
        c_names.add(v.c_name)
        vrs[v.vr] = v.name
    by_name = spec.by_name
    inputs_and_states = {v.name for v in spec.variables if v.causality == "input"}
    for v in spec.variables:
        if v.derivative_of is not None:
            state = by_name.get(v.derivative_of)
            if state is None:
                raise ConfigError(f"{where}: {v.name!r} is the derivative of unknown variable {v.derivative_of!r}"
                                  f"{did_you_mean(v.derivative_of, by_name)}")
            if v.type != "Real" or state.type != "Real" or state.variability != "continuous":
                raise ConfigError(f"{where}: state {state.name!r} and derivative {v.name!r} must be continuous Real")
            if state.causality not in ("output", "local"):
                raise ConfigError(f"{where}: state {state.name!r} must have causality output or local")
            inputs_and_states.add(state.name)
    for v in spec.event_indicators:
        if v.type != "Real" or v.causality not in ("output", "local") or v.variability != "continuous":
            raise ConfigError(f"{where}: event indicator {v.name!r} must be a continuous Real output or local")
    if spec.has_events and spec.step_hook:
        raise ConfigError(f"{where}: a model with events (model exchange) cannot have a step_hook (co-simulation)")
    if spec.co_simulation_events and not spec.events:
        raise ConfigError(f"{where}: co_simulation_events = true needs events = true in [model] (and model_event "
                          "in model.c)")
    if spec.event_indicators and not spec.events:
        raise ConfigError(f"{where}: the model has event indicators; set events = true in [model] and define "
                          "model_event in model.c (what happens at a zero crossing)")
    clocks = {v.name for v in spec.clock_variables}
    if spec.scheduled_execution and not any(v.causality == "input" for v in spec.clock_variables):
        raise ConfigError(f"{where}: scheduled_execution = true needs input clocks (each activates a model partition)")
    for v in spec.clock_variables:
        if spec.scheduled_execution and v.causality == "input" and v.priority is None:
            raise ConfigError(f"{where}: input clock {v.name!r} needs a priority (scheduled execution)")
    if clocks and not spec.co_simulation_events:
        raise ConfigError(f"{where}: clocks need co_simulation_events = true (FMI 3.0 co-simulation in event mode)")
    for v in spec.variables:
        for c in v.clocks or []:
            if c not in clocks:
                raise ConfigError(f"{where}: {v.name!r} is clocked by {c!r}, which is not a clock{did_you_mean(c, clocks)}")
        if v.clocks and v.variability != "discrete":
            raise ConfigError(f"{where}: clocked variable {v.name!r} must be discrete")
    for v in spec.variables:
        for dep in v.depends_on or []:
            if dep not in inputs_and_states:
                raise ConfigError(f"{where}: {v.name!r} depends_on {dep!r}, which is not an input or state"
                                  f"{did_you_mean(dep, inputs_and_states)}")


def _token(spec: ModelSpec) -> str:
    """Instantiation token / GUID: a hash of the model's sources, so a rebuilt model gets a new one."""
    digest = hashlib.sha256()
    for path in sorted(spec.source_dir.iterdir()):
        if path.is_file() and path.suffix in (".toml", ".c", ".h"):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=4)) + "}"


# C header ---------------------------------------------------------------------------------------
def _c_literal(v: VariableSpec) -> str:
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Integer":
        return str(int(v.start))
    return repr(float(v.start))


def generate_header(spec: ModelSpec) -> str:
    """The text of model_variables.h: the Model struct, start values and value-reference tables."""
    states = spec.states
    real_inputs = [v for v in spec.variables if v.causality == "input" and v.type == "Real"]
    causality_ids = {"independent": "MODEL_INDEPENDENT", "parameter": "MODEL_PARAMETER",
                     "calculatedParameter": "MODEL_CALCULATED_PARAMETER", "input": "MODEL_INPUT",
                     "output": "MODEL_OUTPUT", "local": "MODEL_LOCAL"}
    fields = [f"    {C_TYPES[v.type]} {v.c_name};" + (f"  /* {v.name} [{v.unit}] */" if v.unit else "")
              for v in spec.variables if v.name not in ("time", "n_substeps", "max_substep")]
    ordered = sorted(spec.variables, key=lambda v: v.vr)
    table = [f"    {{{v.vr}u, MODEL_{v.type.upper()}, offsetof(Model, {v.c_name}), {causality_ids[v.causality]}, "
             f"{int(_settable_after_init(v))}, {_c_string(v.name)}}}," for v in ordered]
    starts = [f"    m->{v.c_name} = {_c_literal(v)};" for v in spec.variables if v.start is not None]
    state_offsets = ", ".join(f"offsetof(Model, {s.c_name})" for s, _ in states) or "0"
    der_offsets = ", ".join(f"offsetof(Model, {d.c_name})" for _, d in states) or "0"
    input_offsets = ", ".join(f"offsetof(Model, {u.c_name})" for u in real_inputs) or "0"
    input_vrs = ", ".join(f"{u.vr}u" for u in real_inputs) or "0u"
    indicator_offsets = ", ".join(f"offsetof(Model, {z.c_name})" for z in spec.event_indicators) or "0"
    clocks = spec.clock_variables
    fields += [f"    double {c.c_name}_interval;  /* clock {c.name}: its interval in s (countdown: set to tick) */"
               for c in clocks]
    starts += [f"    m->{c.c_name}_interval = {float(c.interval)!r};" for c in clocks if c.interval is not None]
    starts += [f"    m->{c.c_name}_interval = CLOCK_UNSET;" for c in clocks
               if c.interval is None and c.interval_variability == "countdown"]
    clock_rows = "\n".join(
        f"    {{{c.vr}u, offsetof(Model, {c.c_name}), offsetof(Model, {c.c_name}_interval), "
        f"CLOCK_{c.interval_variability.upper()}, {float(c.shift or 0.0)!r}, {int(c.causality == 'input')}}},"
        for c in sorted(clocks, key=lambda c: c.vr)) or "    {0u, 0, 0, CLOCK_CONSTANT, 0.0, 0},"
    return f"""/* Generated by fmus/modeldescription.py from {spec.name}/model.toml -- do not edit. */
#ifndef COSIM_MODEL_VARIABLES_H
#define COSIM_MODEL_VARIABLES_H

#include <stdbool.h>
#include <stddef.h>

#define MODEL_IDENTIFIER_STRING {_c_string(spec.name)}
#define MODEL_INSTANTIATION_TOKEN {_c_string(spec.token)}
#define MODEL_N_STATES {len(states)}
#define MODEL_N_REAL_INPUTS {len(real_inputs)}
#define MODEL_N_VARIABLES {len(spec.variables)}
#define MODEL_HAS_STEP_HOOK {int(spec.step_hook)}
#define MODEL_DERIVATIVES_USE_OUTPUTS {int(spec.derivatives_use_outputs)}
#define MODEL_HAS_EVENTS {int(spec.events)}
#define MODEL_HAS_DIRECTIONAL {int(spec.directional_derivatives)}
#define MODEL_N_EVENT_INDICATORS {len(spec.event_indicators)}
#define MODEL_N_CLOCKS {len(clocks)}

typedef struct Model {{
    double time;
{chr(10).join(fields)}
    int n_substeps;
    double max_substep;
    char message[MODEL_MESSAGE_SIZE];
    bool terminate;
    double next_event_time;
    bool step_event;
}} Model;

#ifdef MODEL_GLUE
typedef enum {{ MODEL_REAL, MODEL_INTEGER, MODEL_BOOLEAN, MODEL_CLOCK }} ModelType;
typedef enum {{ MODEL_INDEPENDENT, MODEL_PARAMETER, MODEL_CALCULATED_PARAMETER, MODEL_INPUT, MODEL_OUTPUT,
               MODEL_LOCAL }} ModelCausality;

typedef struct {{
    unsigned int vr;
    ModelType type;
    size_t offset;
    ModelCausality causality;
    int settable_after_init;      /* inputs and tunable parameters */
    const char *name;
}} ModelVariableInfo;

/* sorted by value reference */
static const ModelVariableInfo MODEL_VARIABLES[MODEL_N_VARIABLES] = {{
{chr(10).join(table)}
}};

static const size_t MODEL_STATE_OFFSETS[MODEL_N_STATES + 1] = {{{state_offsets}}};
static const size_t MODEL_DERIVATIVE_OFFSETS[MODEL_N_STATES + 1] = {{{der_offsets}}};
static const size_t MODEL_REAL_INPUT_OFFSETS[MODEL_N_REAL_INPUTS + 1] = {{{input_offsets}}};
static const unsigned int MODEL_REAL_INPUT_VRS[MODEL_N_REAL_INPUTS + 1] = {{{input_vrs}}};
static const size_t MODEL_EVENT_INDICATOR_OFFSETS[MODEL_N_EVENT_INDICATORS + 1] = {{{indicator_offsets}}};

typedef enum {{ CLOCK_CONSTANT, CLOCK_FIXED, CLOCK_CALCULATED, CLOCK_TUNABLE, CLOCK_CHANGING, CLOCK_COUNTDOWN,
               CLOCK_TRIGGERED }} ClockKind;
#define CLOCK_UNSET (-1.0)         /* a countdown clock's interval while the model has set none */

typedef struct {{
    unsigned int vr;
    size_t active;                /* offset of the bool: the clock ticks now */
    size_t interval;              /* offset of its interval (s) */
    ClockKind kind;
    double shift;
    int input;
}} ModelClockInfo;

/* sorted by value reference */
static const ModelClockInfo MODEL_CLOCKS[MODEL_N_CLOCKS + 1] = {{
{clock_rows}
}};

static inline void model_set_start_values(Model *m)
{{
{chr(10).join(starts)}
}}
#endif

#endif
"""


def _settable_after_init(v: VariableSpec) -> bool:
    return v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


# modelDescription.xml ---------------------------------------------------------------------------
def _fmt(value: Any, type_: str) -> str:
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Integer":
        return str(int(value))
    return repr(float(value))


def _attrs(**attrs: Any) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in attrs.items() if v is not None and v != "")


def _units(spec: ModelSpec) -> list[str]:
    units = sorted({v.unit for v in spec.variables if v.unit})
    if not units:
        return []
    return ["  <UnitDefinitions>"] + [f"    <Unit{_attrs(name=u)}/>" for u in units] + ["  </UnitDefinitions>"]


def _initial_unknowns(spec: ModelSpec) -> list[VariableSpec]:
    """What fmpy (and the standard) expect in InitialUnknowns: calculated/approx outputs, states, derivatives."""
    chosen = set()
    for v in spec.variables:
        if v.causality == "output" and (v.initial in ("approx", "calculated") or v.type == "Clock"):
            chosen.add(v.name)
        if v.causality == "calculatedParameter":
            chosen.add(v.name)
    for state, der in spec.states:
        for v in (state, der):
            if v.initial in ("approx", "calculated"):
                chosen.add(v.name)
    return [v for v in spec.variables if v.name in chosen]


def _dependencies(spec: ModelSpec, v: VariableSpec) -> list[str] | None:
    """Names an output/derivative depends on directly, or None (= depends on everything)."""
    state_names = {s.name for s, _ in spec.states}
    if v.depends_on is not None:
        deps = list(v.depends_on)
        if v.name in state_names and v.name not in deps:
            deps.append(v.name)
        return deps
    if v.name in state_names:
        return [v.name]
    return None


def _initial_attribute(v: VariableSpec) -> str | None:
    return None if v.causality in ("input", "independent") else v.initial


def fmi2_model_description(spec: ModelSpec, source_files: list[str]) -> str:
    """modelDescription.xml for FMI 2.0 (model exchange unless the model has a step hook, and co-simulation)."""
    if spec.clock_variables:
        raise ConfigError(f"{spec.source_dir}: a model with clocks is FMI 3.0 only (FMI 2.0 has no clocks)")
    files = "".join(f"\n      <File{_attrs(name=f)}/>" for f in source_files)
    sources = f"\n    <SourceFiles>{files}\n    </SourceFiles>\n  " if source_files else ""
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="2.0"{_attrs(modelName=spec.name, guid=spec.token, description=spec.description, generationTool=GENERATION_TOOL)}'
           f' variableNamingConvention="structured" numberOfEventIndicators="{len(spec.event_indicators)}">']
    provides = ' providesDirectionalDerivative="true"' if spec.directional_derivatives else ""
    if spec.model_exchange:
        not_needed = "false" if spec.has_events else "true"   # a model with events may ask for a step event
        out.append(f'  <ModelExchange{_attrs(modelIdentifier=spec.name)} completedIntegratorStepNotNeeded="{not_needed}"'
                   f' canGetAndSetFMUstate="true" canNotUseMemoryManagementFunctions="true"{provides}>{sources}</ModelExchange>')
    if spec.co_simulation:
        out.append(f'  <CoSimulation{_attrs(modelIdentifier=spec.name)} canHandleVariableCommunicationStepSize="true"'
                   ' canInterpolateInputs="true" maxOutputDerivativeOrder="0" canGetAndSetFMUstate="true"'
                   f' canNotUseMemoryManagementFunctions="true"{provides}>{sources}</CoSimulation>')
    out += _units(spec)
    out.append('  <LogCategories>\n    <Category name="logStatusError"/>\n    <Category name="logAll"/>\n  </LogCategories>')
    out.append(f'  <DefaultExperiment{_attrs(startTime=repr(spec.start_time), stopTime=repr(spec.stop_time), stepSize=repr(spec.step_size))}/>')
    out.append("  <ModelVariables>")
    derivative_index = {d.name: spec.index_fmi2(s.name) for s, d in spec.states}
    for i, v in enumerate(spec.variables, start=1):
        out.append(f"    <!-- {i} -->")
        out.append(f"    <ScalarVariable{_attrs(name=v.name, valueReference=v.vr, description=v.description, causality=v.causality, variability=v.variability, initial=_initial_attribute(v))}>")
        type_attrs: dict[str, Any] = {}
        if v.type == "Real":
            type_attrs["unit"] = v.unit
        if v.name in derivative_index:
            type_attrs["derivative"] = derivative_index[v.name]
        if v.type != "Boolean":
            type_attrs["min"] = _fmt(v.min, v.type) if v.min is not None else None
            type_attrs["max"] = _fmt(v.max, v.type) if v.max is not None else None
        if v.start is not None:
            type_attrs["start"] = _fmt(v.start, v.type)
        out.append(f"      <{v.type}{_attrs(**type_attrs)}/>")
        out.append("    </ScalarVariable>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")

    def unknown(v: VariableSpec, with_deps: bool = True) -> str:
        deps = _dependencies(spec, v) if with_deps else None
        dep_attr = "" if deps is None else f' dependencies="{" ".join(str(spec.index_fmi2(d)) for d in deps)}"'
        return f'      <Unknown index="{spec.index_fmi2(v.name)}"{dep_attr}/>'

    outputs = [v for v in spec.variables if v.causality == "output"]
    if outputs:
        out += ["    <Outputs>"] + [unknown(v) for v in outputs] + ["    </Outputs>"]
    if spec.states:
        out += ["    <Derivatives>"] + [unknown(d) for _, d in spec.states] + ["    </Derivatives>"]
    initial = _initial_unknowns(spec)
    if initial:
        out += ["    <InitialUnknowns>"] + [unknown(v, with_deps=False) for v in initial] + ["    </InitialUnknowns>"]
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def fmi3_model_description(spec: ModelSpec) -> str:
    """modelDescription.xml for FMI 3.0 (model exchange unless the model has a step hook, and co-simulation)."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="3.0"{_attrs(modelName=spec.name, instantiationToken=spec.token, description=spec.description, generationTool=GENERATION_TOOL)}'
           ' variableNamingConvention="structured">']
    provides = ' providesDirectionalDerivatives="true"' if spec.directional_derivatives else ""
    if spec.model_exchange:
        out.append(f'  <ModelExchange{_attrs(modelIdentifier=spec.name)} canGetAndSetFMUState="true"{provides}/>')
    if spec.co_simulation_3:
        events = "true" if spec.co_simulation_events else "false"
        early = (' mightReturnEarlyFromDoStep="true" canReturnEarlyAfterIntermediateUpdate="true"'
                 if spec.co_simulation_events else "")
        out.append(f'  <CoSimulation{_attrs(modelIdentifier=spec.name)} canGetAndSetFMUState="true"'
                   ' canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0"'
                   f' hasEventMode="{events}" providesIntermediateUpdate="{events}"{early}{provides}/>')
    if spec.scheduled_execution:
        out.append(f'  <ScheduledExecution{_attrs(modelIdentifier=spec.name)} canGetAndSetFMUState="true"/>')
    out += _units(spec)
    out.append('  <LogCategories>\n    <Category name="logStatusError"/>\n    <Category name="logAll"/>\n  </LogCategories>')
    out.append(f'  <DefaultExperiment{_attrs(startTime=repr(spec.start_time), stopTime=repr(spec.stop_time), stepSize=repr(spec.step_size))}/>')
    out.append("  <ModelVariables>")
    by_name = spec.by_name
    for v in spec.variables:
        attrs: dict[str, Any] = dict(name=v.name, valueReference=v.vr, description=v.description,
                                     causality=v.causality, variability=v.variability,
                                     initial=_initial_attribute(v))
        if v.type == "Real":
            attrs["unit"] = v.unit
        if v.type != "Boolean":
            attrs["min"] = _fmt(v.min, v.type) if v.min is not None else None
            attrs["max"] = _fmt(v.max, v.type) if v.max is not None else None
        if v.start is not None:
            attrs["start"] = _fmt(v.start, v.type)
        if v.derivative_of:
            attrs["derivative"] = by_name[v.derivative_of].vr
        if v.clocks:
            attrs["clocks"] = " ".join(str(by_name[c].vr) for c in v.clocks)
        if v.type == "Clock":
            attrs.update(initial=None, intervalVariability=v.interval_variability,
                         intervalDecimal=None if v.interval is None else repr(float(v.interval)),
                         shiftDecimal=None if v.shift is None else repr(float(v.shift)), priority=v.priority)
        out.append(f"    <{FMI3_TYPES[v.type]}{_attrs(**attrs)}/>")
    out.append("  </ModelVariables>")
    out.append("  <ModelStructure>")

    def unknown(tag: str, v: VariableSpec, with_deps: bool = True) -> str:
        deps = _dependencies(spec, v) if with_deps else None
        dep_attr = "" if deps is None else f' dependencies="{" ".join(str(by_name[d].vr) for d in deps)}"'
        return f'    <{tag} valueReference="{v.vr}"{dep_attr}/>'

    out += [unknown("Output", v) for v in spec.variables if v.causality == "output"]
    out += [unknown("ContinuousStateDerivative", d) for _, d in spec.states]
    out += [unknown("InitialUnknown", v, with_deps=False) for v in _initial_unknowns(spec)]
    out += [unknown("EventIndicator", z) for z in spec.event_indicators]
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def fmi3_build_description(spec: ModelSpec, source_files: list[str]) -> str:
    """sources/buildDescription.xml for FMI 3.0: which C files make the binary."""
    files = "\n".join(f"        <SourceFile{_attrs(name=f)}/>" for f in source_files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration{_attrs(modelIdentifier=spec.name)}>
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""
