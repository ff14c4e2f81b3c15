"""SSP 1.0 packages: export a scenario as an .ssp, and load an .ssp (ours or another tool's) as a Scenario.

An exported package holds ``SystemStructure.ssd`` (one system: FMU components with their connectors,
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

import atexit
import json
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from cosim.master.algorithm import Experiment
from cosim.core.errors import ConfigError
from cosim.formats.scenario import ComponentSpec, OutputSpec, Scenario, apply_overrides, isolate_if_possible
from cosim.core.variables import TYPES, convert, type_name

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "cosim": "https://github.com/exo-cosim/ssp-annotations"}
OSP_ANNOTATION = "com.opensimulationplatform"
COSIM_ANNOTATION = "org.exo-cosim"
FMU_TYPE = "application/x-fmu-sharedlibrary"
COMPONENT_OPTIONS = ("interface", "solver", "validate", "isolate", "timeout", "map")   # in the annotation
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
    exp = scenario.experiment
    files: dict[str, bytes | Path] = {}
    sources: dict[Path, str] = {}
    elements: list[str] = []
    fmu_names: dict[str, dict[str, str]] = {}   # component -> scenario name -> FMU name
    with tempfile.TemporaryDirectory(prefix="cosim-ssp-") as tmp:
        for name, spec in scenario.components.items():
            comp = system.component(name)
            to_inner = getattr(comp, "to_inner", None) or {n: n for n in comp.variables}
            fmu_names[name] = to_inner
            if spec.source is not None:
                raise ConfigError(f"{spec.where}: {name!r} is a data source ({spec.source}); SSP 1.0 holds FMUs only: "
                                  "leave it out of the package, or export the scenario without it")
            if spec.fmu is not None:
                path = spec.resolve_fmu().resolve()
            elif python_fmus:
                from cosim.formats.fmu_export import export_component

                path = export_component(spec.cls, Path(tmp) / f"{name}.fmu", parameters=spec.parameters,
                                        class_dir=spec.base_dir)
            else:
                raise ConfigError(f"{spec.where}: {name!r} is a Python component ({spec.cls}); an SSP holds FMUs only: "
                                  "export it with python_fmus=True (cosim export-ssp --python-fmus) or leave it out")
            if path not in sources:
                base = path.name
                taken = set(sources.values())
                k = 1
                while f"resources/{base}" in taken:
                    base = f"{path.stem}_{k}{path.suffix}"
                    k += 1
                sources[path] = f"resources/{base}"
                files[sources[path]] = path
            lines = [f'      <ssd:Component name={quoteattr(name)} type="{FMU_TYPE}" source={quoteattr(sources[path])}>',
                     "        <ssd:Connectors>"]
            for var in comp.variables.values():
                if var.causality not in ("input", "output", "parameter"):
                    continue
                if var.kind == "clock":
                    continue
                unit = f" unit={quoteattr(var.unit)}" if var.unit and var.kind == "float" else ""
                lines.append(f"          <ssd:Connector name={quoteattr(to_inner[var.name])} kind=\"{var.causality}\">"
                             f"<ssc:{_SSC_TYPES[var.kind]}{unit}/></ssd:Connector>")
            lines.append("        </ssd:Connectors>")
            values = []
            if spec.fmu is not None:
                values = [(to_inner[comp.variable(k).name], convert(v, comp.variable(k), bounds=False),
                           comp.variable(k).type) for k, v in spec.parameters.items()]
            if values:
                lines.append("        <ssd:ParameterBindings>")
                if parameter_values == "ssv":
                    ssv = f"resources/{name}.ssv"
                    files[ssv] = ('<?xml version="1.0" encoding="UTF-8"?>\n'
                                  + _parameter_set(name, values, "", True) + "\n").encode()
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
                                 f'value="{exp.step * mult!r}"/></ssc:Annotation>')
                if options:
                    lines.append(f'          <ssc:Annotation type="{COSIM_ANNOTATION}"><cosim:Component '
                                 f'options={quoteattr(json.dumps(options, sort_keys=True))}/></ssc:Annotation>')
                lines.append("        </ssd:Annotations>")
            lines.append("      </ssd:Component>")
            elements += lines

        connections = []
        for c in system.connections:
            attrs = (f"startElement={quoteattr(c.src)} startConnector={quoteattr(fmu_names[c.src][c.src_var])} "
                     f"endElement={quoteattr(c.dst)} endConnector={quoteattr(fmu_names[c.dst][c.dst_var])}")
            if c.has_conversion:
                connections.append(f"      <ssd:Connection {attrs}><ssc:LinearTransformation factor=\"{c.gain!r}\" "
                                   f"offset=\"{c.offset!r}\"/></ssd:Connection>")
            else:
                connections.append(f"      <ssd:Connection {attrs}/>")
        order = " ".join(scenario.order)
        approx = {n: m.input_approximation for n, m in system.members.items() if m.input_approximation}
        approx_attr = " ".join(f"{n}:{a}" for n, a in approx.items())
        ssd = "\n".join([
            '<?xml version="1.0" encoding="UTF-8"?>',
            "<ssd:SystemStructureDescription " + " ".join(f'xmlns:{p}="{u}"' for p, u in NS.items() if p != "ssm")
            + f' version="1.0" name={quoteattr(scenario.path.stem)} generationTool="exo-cosim">',
            f"  <ssd:System name={quoteattr(scenario.path.stem)}>",
            "    <ssd:Elements>", *elements, "    </ssd:Elements>",
            *(["    <ssd:Connections>", *connections, "    </ssd:Connections>"] if connections else []),
            "  </ssd:System>",
            f'  <ssd:DefaultExperiment startTime="{exp.start!r}" stopTime="{exp.stop!r}">',
            "    <ssd:Annotations>",
            f'      <ssc:Annotation type="{OSP_ANNOTATION}"><osp:Algorithm><osp:FixedStepAlgorithm '
            f'baseStepSize="{exp.step!r}"/></osp:Algorithm></ssc:Annotation>',
            f'      <ssc:Annotation type="{COSIM_ANNOTATION}"><cosim:Experiment algorithm="{exp.algorithm}" '
            f'inputApproximation="{exp.input_approximation}" order={quoteattr(order)} '
            f'componentInputApproximation={quoteattr(approx_attr)}/>{_output_element(scenario.output)}</ssc:Annotation>',
            "    </ssd:Annotations>",
            "  </ssd:DefaultExperiment>",
            "</ssd:SystemStructureDescription>", ""])
        files["SystemStructure.ssd"] = ssd.encode()
        target.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
            for arcname in sorted(files, key=lambda a: (a != "SystemStructure.ssd", a)):
                data = files[arcname]
                zf.writestr(zipfile.ZipInfo(arcname, date_time=(1980, 1, 1, 0, 0, 0)),
                            data.read_bytes() if isinstance(data, Path) else data, zipfile.ZIP_DEFLATED)
    return target


def _output_element(out: OutputSpec) -> str:
    """The scenario's [output] settings but the CSV path (the output-location rule places it on import)."""
    variables = "" if out.variables is None else f" variables={quoteattr(json.dumps(out.variables))}"
    return f'<cosim:Output{variables} every="{out.every}" precision="{out.precision}"/>'


# import --------------------------------------------------------------------------------------------
_EXTRACTED: list[str] = []


@atexit.register
def _cleanup() -> None:
    for d in _EXTRACTED:
        shutil.rmtree(d, ignore_errors=True)


def _ssd_path(path: Path) -> Path:
    """The .ssd to read for `path`: an .ssp archive (extracted to a temp dir), a folder or an .ssd file."""
    if path.is_dir():
        ssd = path / "SystemStructure.ssd"
    elif path.suffix.lower() == ".ssd":
        ssd = path
    elif zipfile.is_zipfile(path):
        tmp = tempfile.mkdtemp(prefix=f"cosim-ssp-{path.stem}-")
        _EXTRACTED.append(tmp)
        try:
            with zipfile.ZipFile(path) as zf:
                for member in zf.namelist():
                    if Path(member).is_absolute() or ".." in Path(member).parts:
                        raise ConfigError(f"{path}: archive member {member!r} points outside the package")
                zf.extractall(tmp)
        except (zipfile.BadZipFile, EOFError, OSError) as exc:   # is_zipfile only looks at the end record
            raise ConfigError(f"{path}: damaged or truncated SSP package ({exc})") from None
        ssd = Path(tmp) / "SystemStructure.ssd"
    else:
        raise ConfigError(f"{str(path)!r} is not an SSP package (a zip archive), an .ssd file or a folder")
    if not ssd.is_file():
        raise ConfigError(f"{path}: no SystemStructure.ssd in the package")
    return ssd


def _parameters(binding: ET.Element, base: Path, where: str) -> dict[str, Any]:
    source = binding.get("source")
    if source is not None:
        if source.startswith("#"):
            raise ConfigError(f"{where}: parameter binding source {source!r} (a fragment reference) is not supported")
        file = base / source
        if not file.is_file():
            raise ConfigError(f"{where}: parameter file {source!r} not found in the package")
        root = ET.parse(file).getroot()
        psets = [root] if root.tag == f"{{{NS['ssv']}}}ParameterSet" else root.findall("ssv:ParameterSet", NS)
    else:
        psets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise ConfigError(f"{where}: parameter mappings (ssm) are not supported; give the values under their FMU names")
    prefix = binding.get("prefix", "")
    values: dict[str, Any] = {}
    for pset in psets:
        for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name", "")
            if prefix and name.startswith(prefix):
                name = name[len(prefix):]
            for child in p:
                kind = child.tag.split("}")[-1]
                raw = child.get("value")
                if raw is None:
                    continue
                family = TYPES[type_name(kind)].kind if kind in TYPES or kind in ("Real", "Integer") else None
                try:
                    if family == "float":
                        values[name] = float(raw)
                    elif family == "integer":
                        values[name] = int(raw)
                    elif family == "boolean":
                        values[name] = {"true": True, "false": False, "1": True, "0": False}[raw.strip().lower()]
                    elif family in ("string", "enumeration"):
                        values[name] = raw      # an Enumeration value is its item name
                    elif family == "binary":
                        values[name] = bytes.fromhex(raw)
                    else:
                        family = None
                except (ValueError, KeyError):
                    raise ConfigError(f"{where}: parameter {name!r}: {raw!r} is not a valid {kind} value") from None
                if family is None:
                    raise ConfigError(f"{where}: parameter {name!r} has type {kind}, which is not supported")
    return values


def load_ssp(path: str | Path, overrides: dict[str, Any] | None = None, stop_time: float | None = None,
             step: float | None = None, isolate: bool | None = None) -> Scenario:
    """Read an SSP package (or .ssd, or unpacked folder) into a Scenario whose components are its FMUs.

    The step comes from `step`, else the OSP baseStepSize annotation, else the smallest default step
    of the FMUs; without any of these the package cannot run at a fixed step and ConfigError says so.
    """
    import fmpy

    path = Path(path)
    ssd_file = _ssd_path(path)
    base = ssd_file.parent
    where = str(path)
    try:
        root = ET.parse(ssd_file).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f"{where}: SystemStructure.ssd is not well-formed XML: {exc}") from None
    if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise ConfigError(f"{where}: the root element is {root.tag}, not ssd:SystemStructureDescription (SSP 1.0)")
    system = root.find("ssd:System", NS)
    if system is None:
        raise ConfigError(f"{where}: no ssd:System")

    components: dict[str, ComponentSpec] = {}
    renamed: dict[str, dict[str, str]] = {}   # component -> FMU name -> scenario name (from a stored map)
    default_steps: list[float] = []
    hints: dict[str, float] = {}
    elements = system.find("ssd:Elements", NS)
    for el in (list(elements) if elements is not None else []):
        kind = el.tag.split("}")[-1]
        name = el.get("name", "")
        cwhere = f"{where}: component {name!r}"
        if kind == "System":
            raise ConfigError(f"{cwhere}: nested systems are not supported; flatten the SSP")
        if kind != "Component":
            raise ConfigError(f"{cwhere}: element {kind} is not supported (FMU components only)")
        type_ = el.get("type", FMU_TYPE)
        if type_ != FMU_TYPE:
            raise ConfigError(f"{cwhere}: type {type_!r} is not an FMU ({FMU_TYPE}); only FMU components can run")
        source = el.get("source")
        if not source:
            raise ConfigError(f"{cwhere}: no source")
        if "://" in source and not source.startswith("file:"):
            raise ConfigError(f"{cwhere}: source {source!r} is a remote URI; only FMUs inside the package are supported")
        fmu = (base / source.removeprefix("file:")).resolve()
        if not fmu.is_file():
            raise ConfigError(f"{cwhere}: FMU {source!r} not found in the package")
        params: dict[str, Any] = {}
        for binding in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            params.update(_parameters(binding, base, cwhere))
        hint = el.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:StepSizeHint", NS)
        if hint is not None:
            hints[name] = float(hint.get("value"))
        md = fmpy.read_model_description(str(fmu), validate=False)
        if md.defaultExperiment is not None and md.defaultExperiment.stepSize:
            default_steps.append(float(md.defaultExperiment.stepSize))
        spec = ComponentSpec(name=name, fmu=fmu, parameters=params, base_dir=base,
                             fmi_version=md.fmiVersion, where=cwhere)
        ours = el.find(f"ssd:Annotations/ssc:Annotation[@type='{COSIM_ANNOTATION}']/cosim:Component", NS)
        if ours is not None:
            _apply_options(spec, ours.get("options", "{}"), cwhere)
            renamed[name] = {fmu_name: scen for scen, (fmu_name, _) in spec.map.items()}
            spec.parameters = {renamed[name].get(k, k): v for k, v in spec.parameters.items()}
        components[name] = spec

    connections: list[dict[str, Any]] = []
    conns = system.find("ssd:Connections", NS)
    for i, c in enumerate(list(conns) if conns is not None else []):
        cw = f"{where}: connection {i}: "
        if c.get("startElement") is None or c.get("endElement") is None:
            raise ConfigError(f"{cw}connections to the system's own connectors are not supported")
        src, dst = c.get("startElement"), c.get("endElement")
        src_var = renamed.get(src, {}).get(c.get("startConnector"), c.get("startConnector"))
        dst_var = renamed.get(dst, {}).get(c.get("endConnector"), c.get("endConnector"))
        conn: dict[str, Any] = {"from": f"{src}.{src_var}", "to": f"{dst}.{dst_var}", "where": cw}
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is not None:
            conn["gain"] = float(lt.get("factor", 1.0))
            conn["offset"] = float(lt.get("offset", 0.0))
        if c.find("ssc:ConversionBase", NS) is not None or c.find("ssc:MapTransformation", NS) is not None:
            raise ConfigError(f"{cw}only linear transformations are supported")
        connections.append(conn)

    de = root.find("ssd:DefaultExperiment", NS)
    start = float(de.get("startTime", 0.0)) if de is not None else 0.0
    stop = float(de.get("stopTime")) if de is not None and de.get("stopTime") else None
    algorithm, approximation, order, per_comp = "jacobi", "zoh", [], {}
    output = OutputSpec()
    if de is not None:
        fs = de.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if step is None and fs is not None:
            step = float(fs.get("baseStepSize"))
        ours = de.find(f"ssd:Annotations/ssc:Annotation[@type='{COSIM_ANNOTATION}']/cosim:Experiment", NS)
        if ours is not None:
            algorithm = ours.get("algorithm", algorithm)
            approximation = ours.get("inputApproximation", approximation)
            order = ours.get("order", "").split()
            per_comp = dict(item.split(":", 1) for item in ours.get("componentInputApproximation", "").split())
        out = de.find(f"ssd:Annotations/ssc:Annotation[@type='{COSIM_ANNOTATION}']/cosim:Output", NS)
        if out is not None:
            variables = out.get("variables")
            output = OutputSpec(variables=None if variables is None else json.loads(variables),
                                every=int(out.get("every", 1)), precision=int(out.get("precision", 12)))
    if step is None and default_steps:
        step = min(default_steps)
    if step is None:
        raise ConfigError(f"{where}: the package gives no step size (no osp:FixedStepAlgorithm baseStepSize and no "
                          "FMU default experiment step); give one")
    if stop_time is not None:
        from cosim.formats.scenario import _check_stop_time

        _check_stop_time(stop_time, start, step)
        stop = float(stop_time)
    if stop is None:
        raise ConfigError(f"{where}: the package gives no stop time (ssd:DefaultExperiment stopTime); give one")
    for name, h in hints.items():
        mult = h / step
        if abs(mult - round(mult)) > 1e-9 * max(1.0, mult) or round(mult) < 1:
            raise ConfigError(f"{where}: component {name!r}: step size hint {h!r} s is not a whole multiple of the "
                              f"base step {step!r} s")
        components[name].step_multiplier = int(round(mult))
    for name, approx in per_comp.items():
        if name in components:
            components[name].input_approximation = approx
    experiment = Experiment(start=start, stop=stop, step=step, algorithm=algorithm, input_approximation=approximation)
    experiment.check(f"{where}: DefaultExperiment: ")
    notes = [note for spec in components.values() for note in isolate_if_possible(spec)] if isolate else []
    apply_overrides(components, overrides)
    return Scenario(path=path, experiment=experiment, components=components, connections=connections,
                    output=output, events=[], order=[n for n in order if n in components], notes=notes)


def _apply_options(spec: ComponentSpec, text: str, where: str) -> None:
    """Set the options our export stored (COMPONENT_OPTIONS), checked as a scenario's would be."""
    from cosim.fmi.mapping import parse_map
    from cosim.formats.scenario import _interface

    try:
        options = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{where}: the {COSIM_ANNOTATION} options are not JSON: {exc}") from None
    unknown = set(options) - set(COMPONENT_OPTIONS)
    if unknown:
        raise ConfigError(f"{where}: unknown {COSIM_ANNOTATION} options {sorted(unknown)}; known: {COMPONENT_OPTIONS}")
    spec.interface = _interface(options.get("interface", spec.interface), where)
    spec.solver = dict(options.get("solver", {}))
    spec.validate = bool(options.get("validate", True))
    spec.isolate = options.get("isolate")
    spec.timeout = options.get("timeout")
    spec.map = parse_map({k: v if isinstance(v, str) else {"name": v[0], **({"unit": v[1]} if v[1] else {})}
                          for k, v in options.get("map", {}).items()}, where)


def is_ssp(path: str | Path) -> bool:
    """Whether `path` names an SSP package, an .ssd file or a folder holding SystemStructure.ssd."""
    p = Path(path)
    return p.suffix.lower() in (".ssp", ".ssd") or (p.is_dir() and (p / "SystemStructure.ssd").is_file())
