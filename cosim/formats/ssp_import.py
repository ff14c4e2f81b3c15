"""SSP 1.0 import: an .ssp package (ours or another tool's), an .ssd file or an unpacked folder read as a Scenario.

Other tools' packages arrive hierarchical: systems nested in systems, system-level connectors that signals and
parameters pass through, parameter bindings (inline, ``.ssv``, ``.ssm`` mappings) on systems and components.
The import flattens them: a component of system ``sub`` is the component ``sub.name`` (its variables
``sub.name.variable``), a chain of connections through system connectors becomes one connection between the
FMU variables it joins (linear transformations composed), and a value bound to a system connector reaches
the component variables that connector feeds. Every element and attribute is read or refused by name
(cosim.formats.ssp_xml), so nothing in a package is ignored silently.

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
from cosim.core.errors import ConfigError, FMUError, did_you_mean, nearby_files
from cosim.core.experiment import Experiment
from cosim.core.step_control_settings import StepControl
from cosim.fmi import archive
from cosim.formats.overrides import apply_overrides
from cosim.formats.scenario import OutputSpec, Scenario, check_stop_time, isolate_if_possible
from cosim.formats.ssp_export import (COMPONENT_OPTIONS, COSIM_ANNOTATION, FMU_TYPE, OSP_ANNOTATION,  # noqa: F401
                                      export_ssp)
from cosim.formats.ssp_system import Flattener, Package, check_annotations
from cosim.formats.ssp_xml import NS, Document, tag

__all__ = ["COMPONENT_OPTIONS", "NS", "export_ssp", "load_ssp"]   # export_ssp: both directions from here



def _ssd_path(path: Path) -> tuple[Path, Path]:
    """The .ssd to read for `path` (an .ssp archive, extracted to a temp dir, a folder or an .ssd file) and the
    package's root folder."""
    if not path.exists():
        raise ConfigError(f"file not found: {str(path)!r}{nearby_files(path, ('.ssp', '.ssd'))}")
    if path.is_dir():
        ssd, root = path / "SystemStructure.ssd", path
    elif path.suffix.lower() == ".ssd":
        ssd, root = path, path.parent
    elif zipfile.is_zipfile(path):
        try:
            folder = archive.unpack(path, f"cosim-ssp-{path.stem}-")
        except FMUError as exc:
            raise ConfigError(f"{path}: SSP package: {exc}") from None
        ssd, root = Path(folder) / "SystemStructure.ssd", Path(folder)
    else:
        raise ConfigError(f"{str(path)!r} is not an SSP package (a zip archive), an .ssd file or a folder")
    if not ssd.is_file():
        raise ConfigError(f"{path}: no SystemStructure.ssd in the package")
    return ssd, root


def load_ssp(path: str | Path, overrides: dict[str, Any] | None = None, stop_time: float | None = None,
             step: float | None = None, isolate: bool | None = None) -> Scenario:
    """Read an SSP package (or .ssd, or unpacked folder) into a Scenario whose components are its FMUs.

    The step comes from `step`, else the OSP baseStepSize annotation, else the smallest default step
    of the FMUs; without any of these the package cannot run at a fixed step and ConfigError says so.
    """
    path = Path(path)
    ssd_file, root_dir = _ssd_path(path)
    where = str(path)
    package = Package(root_dir, where)
    doc = Document.read(ssd_file, f"{where}: {package.relative(ssd_file)}" if path.is_file() and
                        path.suffix.lower() != ".ssd" else str(ssd_file))
    root = doc.root
    if tag(root) != "ssd:SystemStructureDescription":
        raise ConfigError(f"{where}: the root element is {root.tag}, not ssd:SystemStructureDescription (SSP 1.0)")
    doc.check(root)
    doc.attr(root, "version", required=True)
    check_annotations(doc, root)
    systems = root.findall("ssd:System", NS)
    if len(systems) != 1:
        raise ConfigError(f"{doc.where(root)}: holds {len(systems)} ssd:System elements; it takes exactly one")
    flat = Flattener(doc, package)
    flat.system(systems[0], "", 0)
    components, connections, notes = flat.result()
    default_steps = [s for s in flat.default_steps if s]
    experiment, order, per_comp, output = _read_experiment(doc, root.find("ssd:DefaultExperiment", NS), where, step,
                                                           stop_time, default_steps)
    for name, h in flat.hints.items():
        mult = h / experiment.step
        if abs(mult - round(mult)) > 1e-9 * max(1.0, mult) or round(mult) < 1:
            raise ConfigError(f"{where}: component {name!r}: step size hint {h!r} s is not a whole multiple of the "
                              f"base step {experiment.step!r} s")
        components[name].step_multiplier = int(round(mult))
    for name, approx in per_comp.items():
        if name not in components:
            raise ConfigError(f"{where}: the {COSIM_ANNOTATION} annotation's componentInputApproximation names "
                              f"{name!r}, which is not a component{did_you_mean(name, components)}")
        components[name].input_approximation = approx
    notes += [note for spec in components.values() for note in isolate_if_possible(spec)] if isolate else []
    apply_overrides(components, overrides)
    unknown = [n for n in order if n not in components]
    if unknown:
        raise ConfigError(f"{where}: the {COSIM_ANNOTATION} annotation's order names {unknown[0]!r}, which is not a "
                          f"component{did_you_mean(unknown[0], components)}")
    return Scenario(path=path, experiment=experiment, components=components, connections=connections,
                    output=output, events=[], order=order, notes=notes)


def _read_experiment(doc: Document, de: ET.Element | None, where: str, step: float | None,
                     stop_time: float | None, default_steps: list[float]
                     ) -> tuple[Experiment, list[str], dict[str, str], OutputSpec]:
    """ssd:DefaultExperiment with the OSP step and our annotation: the experiment, the stepping order, the
    per-component input approximations and [output]."""
    start, stop = 0.0, None
    algorithm, approximation, order, per_comp, coupling, event_mode = "jacobi", "zoh", [], {}, None, False
    output = OutputSpec()
    control: dict[str, Any] = {}
    if de is not None:
        doc.check(de)
        check_annotations(doc, de)
        start = doc.attr(de, "startTime", kind=float, default=0.0)
        stop = doc.attr(de, "stopTime", kind=float)
        annotation = "ssd:Annotations/ssc:Annotation[@type='{}']/"
        osp = de.find(annotation.format(OSP_ANNOTATION) + "osp:Algorithm", NS)
        if osp is not None:
            algorithms = [tag(a) for a in osp]
            if algorithms != ["osp:FixedStepAlgorithm"]:
                raise ConfigError(f"{doc.where(osp)}: the OSP algorithm {', '.join(algorithms) or '(none)'} is not "
                                  "supported; osp:FixedStepAlgorithm is")
            fixed = osp.find("osp:FixedStepAlgorithm", NS)
            base = doc.attr(fixed, "baseStepSize", kind=float, required=True)
            step = base if step is None else step
        ours = de.find(annotation.format(COSIM_ANNOTATION) + "cosim:Experiment", NS)
        if ours is not None:
            algorithm, approximation, order, per_comp, coupling = _our_experiment(doc, ours, where)
            event_mode = doc.attr(ours, "eventMode", kind=bool, default=False)
        control = _step_control(doc, de.find(annotation.format(COSIM_ANNOTATION) + "cosim:StepControl", NS),
                                de.find(annotation.format(COSIM_ANNOTATION) + "cosim:RealTime", NS))
        out = de.find(annotation.format(COSIM_ANNOTATION) + "cosim:Output", NS)
        if out is not None:
            output = OutputSpec(variables=_json(doc, out, "variables", list),
                                every=doc.attr(out, "every", kind=int, default=1),
                                precision=doc.attr(out, "precision", kind=int, default=12))
            if output.every < 1:
                raise ConfigError(f"{doc.where(out)}: every={output.every!r} must be >= 1")
    if step is None and default_steps:
        step = min(default_steps)
    if step is None:
        raise ConfigError(f"{where}: the package gives no step size (no osp:FixedStepAlgorithm baseStepSize and no "
                          "FMU default experiment step); give one")
    if stop_time is not None:
        check_stop_time(stop_time, start, step)
        stop = float(stop_time)
    if stop is None:
        raise ConfigError(f"{where}: the package gives no stop time (ssd:DefaultExperiment stopTime); give one")
    experiment = Experiment(start=start, stop=stop, step=step, algorithm=algorithm, input_approximation=approximation,
                            coupling=coupling, event_mode=event_mode, **control)
    experiment.check(f"{where}: DefaultExperiment: ")
    return experiment, order, per_comp, output


def _our_experiment(doc: Document, ours: ET.Element, where: str
                    ) -> tuple[str, str, list[str], dict[str, str], Coupling | None]:
    """Our annotation's cosim:Experiment: algorithm, input approximation, order, per-component approximations and
    iterative coupling."""
    algorithm = doc.attr(ours, "algorithm", default="jacobi")
    approximation = doc.attr(ours, "inputApproximation", default="zoh")
    coupling = None
    order = doc.attr(ours, "order", default="").split()
    items = doc.attr(ours, "componentInputApproximation", default="").split()
    if any(":" not in item for item in items):
        raise ConfigError(f"{doc.where(ours)}: componentInputApproximation={' '.join(items)!r} is not a "
                          "list of component:approximation")
    per_comp = dict(item.rsplit(":", 1) for item in items)
    if ours.get("coupling"):
        try:
            coupling = Coupling(**json.loads(ours.get("coupling")))
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{where}: the {COSIM_ANNOTATION} annotation's coupling "
                              f"{ours.get('coupling')!r} is not [experiment.coupling] as JSON: {exc}") from None
    return algorithm, approximation, order, per_comp, coupling


def _json(doc: Document, el: ET.Element, name: str, kind: type) -> Any:
    """A JSON attribute our export wrote (None when absent), checked to be of `kind`."""
    raw = doc.attr(el, name)
    if raw is None:
        return None
    try:
        value = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{doc.where(el)}: {name}={raw!r} is not JSON: {exc}") from None
    if not isinstance(value, kind):
        raise ConfigError(f"{doc.where(el)}: {name}={raw!r} is not a JSON {kind.__name__}")
    return value


def _step_control(doc: Document, element: ET.Element | None, real_time: ET.Element | None) -> dict[str, Any]:
    """The step_control and real_time our export stored (checked with the experiment)."""
    out: dict[str, Any] = {}
    if element is not None:
        out["step_control"] = StepControl(
            tolerance=doc.attr(element, "tolerance", kind=float, required=True),
            min_step=doc.attr(element, "minStep", kind=float, required=True),
            max_step=doc.attr(element, "maxStep", kind=float, required=True),
            method=doc.attr(element, "method", required=True),
            bonds=tuple(tuple(b) for b in _json(doc, element, "bonds", list) or []))
    if real_time is not None:
        out["real_time"] = doc.attr(real_time, "factor", kind=float, required=True)
    return out
