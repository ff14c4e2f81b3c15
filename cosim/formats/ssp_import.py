"""SSP 1.0 import: an .ssp package (ours or another tool's), an .ssd file or an unpacked folder read as a Scenario.

Our own packages (cosim.formats.ssp_export) carry what SSP has no element for in annotations of type
``org.exo-cosim`` (algorithm, order, input approximation, the component options and ``[output]``); they are read
back here, so a round trip gives the scenario again, option for option. A package is unpacked into a temporary
folder (cosim.fmi.archive) that lives as long as the process: the scenario's FMUs are loaded from it.
"""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any

from cosim.core.coupling_settings import Coupling
from cosim.core.errors import ConfigError, FMUError, nearby_files
from cosim.core.experiment import Experiment
from cosim.core.step_control_settings import StepControl
from cosim.core.variables import TYPES, type_name
from cosim.fmi import archive
from cosim.fmi.mapping import parse_map
from cosim.formats.overrides import apply_overrides
from cosim.formats.scenario import ComponentSpec, OutputSpec, Scenario, _check_stop_time, _interface, isolate_if_possible
from cosim.formats.ssp_export import (COMPONENT_OPTIONS, COSIM_ANNOTATION, FMU_TYPE, NS, OSP_ANNOTATION,  # noqa: F401
                                      export_ssp)

__all__ = ["COMPONENT_OPTIONS", "NS", "export_ssp", "is_ssp", "load_ssp"]   # export_ssp: both directions from here

# SSP 1.0 connector and parameter types by kind (SSP 1.0 has one Real and one Integer; Enumerations
# travel as their item number)


# export --------------------------------------------------------------------------------------------


def _ssd_path(path: Path) -> Path:
    """The .ssd to read for `path`: an .ssp archive (extracted to a temp dir), a folder or an .ssd file."""
    if not path.exists():
        raise ConfigError(f"file not found: {str(path)!r}{nearby_files(path, ('.ssp', '.ssd'))}")
    if path.is_dir():
        ssd = path / "SystemStructure.ssd"
    elif path.suffix.lower() == ".ssd":
        ssd = path
    elif zipfile.is_zipfile(path):
        try:
            folder = archive.unpack(path, f"cosim-ssp-{path.stem}-")
        except FMUError as exc:
            raise ConfigError(f"{path}: SSP package: {exc}") from None
        ssd = Path(folder) / "SystemStructure.ssd"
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
    path = Path(path)
    ssd_file = _ssd_path(path)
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
    components, renamed, default_steps, hints = _read_components(system, ssd_file.parent, where)
    connections = _read_connections(system, renamed, where)
    experiment, order, per_comp, output = _read_experiment(root.find("ssd:DefaultExperiment", NS), where, step,
                                                           stop_time, default_steps)
    for name, h in hints.items():
        mult = h / experiment.step
        if abs(mult - round(mult)) > 1e-9 * max(1.0, mult) or round(mult) < 1:
            raise ConfigError(f"{where}: component {name!r}: step size hint {h!r} s is not a whole multiple of the "
                              f"base step {experiment.step!r} s")
        components[name].step_multiplier = int(round(mult))
    for name, approx in per_comp.items():
        if name in components:
            components[name].input_approximation = approx
    notes = [note for spec in components.values() for note in isolate_if_possible(spec)] if isolate else []
    apply_overrides(components, overrides)
    return Scenario(path=path, experiment=experiment, components=components, connections=connections,
                    output=output, events=[], order=[n for n in order if n in components], notes=notes)


def _read_components(system: ET.Element, base: Path, where: str) -> tuple[dict[str, ComponentSpec], dict, list, dict]:
    """The FMU components: their specs, the names our map annotation renames (component -> FMU name -> scenario
    name), the FMUs' default steps and the OSP step size hints."""
    import fmpy

    components: dict[str, ComponentSpec] = {}
    renamed: dict[str, dict[str, str]] = {}
    default_steps: list[float] = []
    hints: dict[str, float] = {}
    elements = system.find("ssd:Elements", NS)
    for el in (list(elements) if elements is not None else []):
        name = el.get("name", "")
        cwhere = f"{where}: component {name!r}"
        fmu = _component_source(el, base, cwhere)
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
    return components, renamed, default_steps, hints


def _component_source(el: ET.Element, base: Path, cwhere: str) -> Path:
    """The FMU file of an ssd:Component inside the package (other elements and remote sources are refused)."""
    kind = el.tag.split("}")[-1]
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
    return fmu


def _read_connections(system: ET.Element, renamed: dict[str, dict[str, str]], where: str) -> list[dict[str, Any]]:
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
    return connections


def _read_experiment(de: ET.Element | None, where: str, step: float | None, stop_time: float | None,
                     default_steps: list[float]) -> tuple[Experiment, list[str], dict[str, str], OutputSpec]:
    """ssd:DefaultExperiment with the OSP step and our annotation: the experiment, the stepping order, the
    per-component input approximations and [output]."""
    start = float(de.get("startTime", 0.0)) if de is not None else 0.0
    stop = float(de.get("stopTime")) if de is not None and de.get("stopTime") else None
    algorithm, approximation, order, per_comp, coupling = "jacobi", "zoh", [], {}, None
    output = OutputSpec()
    control: dict[str, Any] = {}
    if de is not None:
        annotation = "ssd:Annotations/ssc:Annotation[@type='{}']/"
        fs = de.find(annotation.format(OSP_ANNOTATION) + "osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if step is None and fs is not None:
            step = float(fs.get("baseStepSize"))
        ours = de.find(annotation.format(COSIM_ANNOTATION) + "cosim:Experiment", NS)
        if ours is not None:
            algorithm = ours.get("algorithm", algorithm)
            approximation = ours.get("inputApproximation", approximation)
            order = ours.get("order", "").split()
            per_comp = dict(item.split(":", 1) for item in ours.get("componentInputApproximation", "").split())
            if ours.get("coupling"):
                try:
                    coupling = Coupling(**json.loads(ours.get("coupling")))
                except (ValueError, TypeError) as exc:
                    raise ConfigError(f"{where}: the {COSIM_ANNOTATION} annotation's coupling "
                                      f"{ours.get('coupling')!r} is not [experiment.coupling] as JSON: {exc}") from None
        control = _step_control(de.find(annotation.format(COSIM_ANNOTATION) + "cosim:StepControl", NS),
                                de.find(annotation.format(COSIM_ANNOTATION) + "cosim:RealTime", NS))
        out = de.find(annotation.format(COSIM_ANNOTATION) + "cosim:Output", NS)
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
        _check_stop_time(stop_time, start, step)
        stop = float(stop_time)
    if stop is None:
        raise ConfigError(f"{where}: the package gives no stop time (ssd:DefaultExperiment stopTime); give one")
    experiment = Experiment(start=start, stop=stop, step=step, algorithm=algorithm, input_approximation=approximation,
                            coupling=coupling, **control)
    experiment.check(f"{where}: DefaultExperiment: ")
    return experiment, order, per_comp, output


def _step_control(element: ET.Element | None, real_time: ET.Element | None) -> dict[str, Any]:
    """The step_control and real_time our export stored (checked with the experiment)."""
    out: dict[str, Any] = {}
    if element is not None:
        out["step_control"] = StepControl(
            tolerance=float(element.get("tolerance")), min_step=float(element.get("minStep")),
            max_step=float(element.get("maxStep")), method=element.get("method"),
            bonds=tuple(tuple(b) for b in json.loads(element.get("bonds", "[]"))))
    if real_time is not None:
        out["real_time"] = float(real_time.get("factor"))
    return out


def _apply_options(spec: ComponentSpec, text: str, where: str) -> None:
    """Set the options our export stored (COMPONENT_OPTIONS), checked as a scenario's would be."""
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
