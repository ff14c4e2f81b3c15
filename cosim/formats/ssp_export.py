"""SSP 1.0 export: a scenario written as an .ssp package (cosim.formats.ssp_import reads it back).

An exported package holds ``SystemStructure.ssd`` (the system, nested where component names are dotted as
importing a nested package makes them, cosim.formats.ssp_hierarchy: FMU components with their connectors,
parameter bindings, connections with linear transformations, and the default experiment) and the
FMUs under ``resources/``. Parameter values are inline ``ssd:ParameterValues`` or, on request, one
``.ssv`` file per component. The fixed step goes into the Open Simulation Platform annotation
(``osp:FixedStepAlgorithm baseStepSize``, read by libcosim) and per-component step multipliers
into ``osp:StepSizeHint``; the master settings libcosim has no word for (algorithm, order, input
approximation) go into an annotation of type ``org.exo-cosim``. So do the component options SSP has
no element for (``interface``, ``solver``, ``validate``, ``isolate``, ``timeout``, ``map``: a
``cosim:Component options`` JSON attribute per component) and the scenario's ``[output]`` variables,
every and precision: reading our own package back gives the scenario again, option for option.

SSP names FMU variables as the FMU declares them, so a component with a ``map`` is exported with
its FMU-side names (the map in the annotation renames them back on import). Python components have no place in an SSP unless exported as FMUs first
(``python_fmus=True`` uses cosim.formats.fmu_export).
"""
from __future__ import annotations

import json
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from cosim.core.errors import ConfigError
from cosim.core.variables import TYPES, convert, type_name
from cosim.fmi.mapping import RenamedComponent
from cosim.formats.fmu_export import export_component
from cosim.formats.scenario import ComponentSpec, OutputSpec, Scenario
from cosim.formats.ssp_hierarchy import Routes, local, nested, system_lines
from cosim.formats.ssp_xml import NS

OSP_ANNOTATION = "com.opensimulationplatform"
COSIM_ANNOTATION = "org.exo-cosim"
FMU_TYPE = "application/x-fmu-sharedlibrary"
COMPONENT_OPTIONS = ("interface", "solver", "validate", "isolate", "timeout", "map", "event_mode",
                     "ticks")   # in the annotation
# SSP 1.0 connector and parameter types by kind (SSP 1.0 has one Real and one Integer; Enumerations
# travel as their item number)
_SSC_TYPES = {"float": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String",
              "enumeration": "Integer", "binary": "Binary"}


# export --------------------------------------------------------------------------------------------
def _value_element(value: Any, type_: str) -> str:
    kind = TYPES[type_name(type_)].kind
    if kind == "boolean":
        return f'<ssv:Boolean value="{"true" if value else "false"}"/>'
    if kind in ("integer", "enumeration"):
        return f'<ssv:Integer value="{int(value)}"/>'
    if kind == "string":
        return f"<ssv:String value={quoteattr(str(value))}/>"
    if kind == "binary":
        return f'<ssv:Binary value="{bytes(value).hex()}"/>'
    return f'<ssv:Real value="{float(value)!r}"/>'


def _parameter_set(name: str, values: list[tuple[str, Any, str]], indent: str, root: bool) -> str:
    ns = f' xmlns:ssv="{NS["ssv"]}" version="1.0"' if root else ""
    lines = [f"{indent}<ssv:ParameterSet{ns} name={quoteattr(name)}>", f"{indent}  <ssv:Parameters>"]
    for pname, value, type_ in values:
        lines.append(f"{indent}    <ssv:Parameter name={quoteattr(pname)}>{_value_element(value, type_)}</ssv:Parameter>")
    lines += [f"{indent}  </ssv:Parameters>", f"{indent}</ssv:ParameterSet>"]
    return "\n".join(lines)


def _options(spec: ComponentSpec) -> dict[str, Any]:
    """The component's options SSP cannot express, those that differ from their defaults."""
    default = ComponentSpec(name=spec.name)
    opts = {k: getattr(spec, k) for k in COMPONENT_OPTIONS if getattr(spec, k) != getattr(default, k)}
    if "map" in opts:
        opts["map"] = {k: list(v) for k, v in opts["map"].items()}
    return opts


def export_ssp(scenario: Scenario, target: str | Path, parameter_values: str = "inline",
               python_fmus: bool = False) -> Path:
    """Write `scenario` as the SSP 1.0 package `target` (.ssp); return its path.

    `parameter_values` is "inline" (ssd:ParameterValues) or "ssv" (resources/<component>.ssv).
    Python components are refused unless `python_fmus`, which exports each as an FMI 2.0 FMU first.
    """
    if parameter_values not in ("inline", "ssv"):
        raise ConfigError(f"parameter_values must be 'inline' or 'ssv', not {parameter_values!r}")
    target = Path(target)
    if scenario.events:
        raise ConfigError(f"{scenario.path}: SSP 1.0 has no timed events; export a scenario without [[events]]")
    system = scenario.build()
    try:
        return _write_package(scenario, system, target, parameter_values, python_fmus)
    finally:
        for comp in system.components:
            comp.free()


def _write_package(scenario: Scenario, system: Any, target: Path, parameter_values: str, python_fmus: bool) -> Path:
    files: dict[str, bytes | Path] = {}      # archive name -> contents or the file to copy
    sources: dict[Path, str] = {}            # FMU file -> its archive name
    elements: dict[str, list[str]] = {}           # component -> its ssd:Component lines
    fmu_names: dict[str, Mapping[str, str]] = {}   # component -> scenario name -> FMU name
    hierarchy = nested(scenario.components)
    with tempfile.TemporaryDirectory(prefix="cosim-ssp-") as tmp:
        for name, spec in scenario.components.items():
            comp = system.component(name)
            fmu_names[name] = _fmu_names(comp)
            path = _component_fmu(spec, python_fmus, Path(tmp))
            if path not in sources:
                sources[path] = _resource_name(path, set(sources.values()))
                files[sources[path]] = path
            elements[name] = _component_element(scenario, system, spec, comp, sources[path], fmu_names[name],
                                                parameter_values, files, local(name) if hierarchy else name)
        routes = Routes()
        for c in system.connections:
            var = system.component(c.src).variable(c.src_var)
            if var.kind == "clock":
                raise ConfigError(f"{scenario.path}: connection {c}: SSP 1.0 has no connector type for clocks, so a "
                                  "clock connection cannot be exported; run the scenario as TOML")
            routes.add(c, fmu_names[c.src][c.src_var], fmu_names[c.dst][c.dst_var], _type_element(var), not hierarchy)
        files["SystemStructure.ssd"] = _ssd_text(scenario, system, system_lines(scenario.path.stem, "", elements,
                                                                                routes)).encode()
        _zip(files, target)
    return target


def _fmu_names(comp: Any) -> Mapping[str, str]:
    """Scenario name -> the FMU's own name (SSP names connectors as the FMU declares them)."""
    return comp.inner_names() if isinstance(comp, RenamedComponent) else {n: n for n in comp.variables}


def _component_fmu(spec: ComponentSpec, python_fmus: bool, tmp: Path) -> Path:
    """The FMU file a component goes into the package as (a Python component exported first, if asked)."""
    if spec.source is not None:
        raise ConfigError(f"{spec.where}: {spec.name!r} is a data source ({spec.source}); SSP 1.0 holds FMUs only: "
                          "leave it out of the package, or export the scenario without it")
    if spec.fmu is not None:
        return spec.resolve_fmu().resolve()
    if python_fmus:
        return export_component(spec.cls, tmp / f"{spec.name}.fmu", parameters=spec.parameters,
                                class_dir=spec.base_dir)
    raise ConfigError(f"{spec.where}: {spec.name!r} is a Python component ({spec.cls}); an SSP holds FMUs only: "
                      "export it with python_fmus=True (cosim export-ssp --python-fmus) or leave it out")


def _resource_name(path: Path, taken: set[str]) -> str:
    base, k = path.name, 1
    while f"resources/{base}" in taken:
        base = f"{path.stem}_{k}{path.suffix}"
        k += 1
    return f"resources/{base}"


def _component_element(scenario: Scenario, system: Any, spec: ComponentSpec, comp: Any, source: str,
                       to_inner: Mapping[str, str], parameter_values: str, files: dict, local: str) -> list[str]:
    """One ssd:Component named `local` in its system: connectors, parameter bindings (inline or an .ssv file
    added to `files`), annotations."""
    name = spec.name
    lines = [f'      <ssd:Component name={quoteattr(local)} type="{FMU_TYPE}" source={quoteattr(source)}>',
             "        <ssd:Connectors>"]
    for var in comp.variables.values():
        if var.causality not in ("input", "output", "parameter") or var.kind == "clock":
            continue
        lines.append(f"          <ssd:Connector name={quoteattr(to_inner[var.name])} kind=\"{var.causality}\">"
                     f"{_type_element(var)}</ssd:Connector>")
    lines.append("        </ssd:Connectors>")
    values = []
    if spec.fmu is not None:
        values = [(to_inner[comp.variable(k).name], convert(v, comp.variable(k), bounds=False),
                   comp.variable(k).type) for k, v in spec.parameters.items()]
    if values:
        lines.append("        <ssd:ParameterBindings>")
        if parameter_values == "ssv":
            ssv = f"resources/{name}.ssv"
            files[ssv] = ('<?xml version="1.0" encoding="UTF-8"?>\n' + _parameter_set(name, values, "", True)
                          + "\n").encode()
            lines.append(f"          <ssd:ParameterBinding source={quoteattr(ssv)}/>")
        else:
            lines += ["          <ssd:ParameterBinding>", "            <ssd:ParameterValues>",
                      _parameter_set(name, values, "              ", False),
                      "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>"]
        lines.append("        </ssd:ParameterBindings>")
    mult = system.members[name].step_multiplier
    options = _options(spec)
    if mult != 1 or options:
        lines.append("        <ssd:Annotations>")
        if mult != 1:
            lines.append(f'          <ssc:Annotation type="{OSP_ANNOTATION}"><osp:StepSizeHint '
                         f'value="{scenario.experiment.step * mult!r}"/></ssc:Annotation>')
        if options:
            lines.append(f'          <ssc:Annotation type="{COSIM_ANNOTATION}"><cosim:Component '
                         f'options={quoteattr(json.dumps(options, sort_keys=True))}/></ssc:Annotation>')
        lines.append("        </ssd:Annotations>")
    return lines + ["      </ssd:Component>"]


def _type_element(var: Any) -> str:
    """The ssc type element of a connector for `var` (with its unit)."""
    unit = f" unit={quoteattr(var.unit)}" if var.unit and var.kind == "float" else ""
    return f"<ssc:{_SSC_TYPES[var.kind]}{unit}/>"


def _ssd_text(scenario: Scenario, system: Any, system_xml: list[str]) -> str:
    """SystemStructure.ssd: the system and the default experiment with the OSP and exo-cosim annotations."""
    exp = scenario.experiment
    order = " ".join(scenario.order)
    approx = {n: m.input_approximation for n, m in system.members.items() if m.input_approximation}
    approx_attr = " ".join(f"{n}:{a}" for n, a in approx.items())
    event_mode = ' eventMode="true"' if exp.event_mode else ""
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<ssd:SystemStructureDescription " + " ".join(f'xmlns:{p}="{u}"' for p, u in NS.items() if p != "ssm")
        + f' version="1.0" name={quoteattr(scenario.path.stem)} generationTool="exo-cosim">',
        *system_xml,
        f'  <ssd:DefaultExperiment startTime="{exp.start!r}" stopTime="{exp.stop!r}">',
        "    <ssd:Annotations>",
        f'      <ssc:Annotation type="{OSP_ANNOTATION}"><osp:Algorithm><osp:FixedStepAlgorithm '
        f'baseStepSize="{exp.step!r}"/></osp:Algorithm></ssc:Annotation>',
        f'      <ssc:Annotation type="{COSIM_ANNOTATION}"><cosim:Experiment algorithm="{exp.algorithm}" '
        f'inputApproximation="{exp.input_approximation}" order={quoteattr(order)} '
        f'componentInputApproximation={quoteattr(approx_attr)}{_coupling_attr(exp)}'
        f'{event_mode}/>{_output_element(scenario.output)}'
        f'{_step_control_element(exp)}</ssc:Annotation>',
        "    </ssd:Annotations>",
        "  </ssd:DefaultExperiment>",
        "</ssd:SystemStructureDescription>", ""])


def _zip(files: dict[str, bytes | Path], target: Path) -> None:
    """The package, deterministic: SystemStructure.ssd first, then sorted, with a fixed date."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for arcname in sorted(files, key=lambda a: (a != "SystemStructure.ssd", a)):
            data = files[arcname]
            zf.writestr(zipfile.ZipInfo(arcname, date_time=(1980, 1, 1, 0, 0, 0)),
                        data.read_bytes() if isinstance(data, Path) else data, zipfile.ZIP_DEFLATED)


def _coupling_attr(exp: Any) -> str:
    """[experiment.coupling] as a JSON attribute of cosim:Experiment ("" without it)."""
    if exp.coupling is None:
        return ""
    return f" coupling={quoteattr(json.dumps({k: getattr(exp.coupling, k) for k in exp.coupling.__slots__}))}"


def _step_control_element(exp: Any) -> str:
    """[experiment.step_control] and real_time (read back by ssp_import._step_control)."""
    out = "" if exp.real_time is None else f'<cosim:RealTime factor="{exp.real_time!r}"/>'
    c = exp.step_control
    if c is not None:
        out += (f'<cosim:StepControl tolerance="{c.tolerance!r}" minStep="{c.min_step!r}" maxStep="{c.max_step!r}" '
                f'method="{c.method}" bonds={quoteattr(json.dumps([list(b) for b in c.bonds]))}/>')
    return out


def _output_element(out: OutputSpec) -> str:
    """The scenario's [output] settings but the CSV path (the output-location rule places it on import)."""
    variables = "" if out.variables is None else f" variables={quoteattr(json.dumps(out.variables))}"
    return f'<cosim:Output{variables} every="{out.every}" precision="{out.precision}"/>'
