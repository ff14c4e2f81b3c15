"""The system tree of an SSD flattened into the components and connections of one scenario (SSP 1.0).

A component of system ``sub`` becomes the component ``sub.name`` (its variables ``sub.name.variable``); a chain of
connections through system connectors becomes one connection between the FMU variables it joins, with the linear
transformations composed; a value bound to a system connector reaches the component variables that connector
feeds (the outer binding wins). `Package` confines every file a package names to the package's folder.
"""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.variables import TYPES, type_name
from cosim.fmi.mapping import parse_map
from cosim.formats.scenario import ComponentSpec, check_interface, parse_ticks
from cosim.formats.ssp_export import COMPONENT_OPTIONS, COSIM_ANNOTATION, FMU_TYPE, OSP_ANNOTATION
from cosim.formats.ssp_parameters import Value, binding_values
from cosim.formats.ssp_xml import NS, Document, tag

KINDS = ("input", "output", "parameter", "calculatedParameter")      # ssd:Connector kind (inout: FMI 1.0 only)
IMPLEMENTATIONS = {"any": "auto", "CoSimulation": "co-simulation", "ModelExchange": "model-exchange"}
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")   # a URI scheme, or a Windows drive (C:)
Node = tuple[str, str]        # (component or system path, connector): one end of a connection


class Package:
    """The folder a package was unpacked to (or holds the .ssd): file names written in it resolved, and
    confined to it: an absolute path, a URI or '..' leading out of the package is refused."""

    def __init__(self, root: Path, label: str) -> None:
        self.root, self.label = root.resolve(), label

    def file(self, source: str, where: str, what: str) -> Path:
        name = source[5:] if source.lower().startswith("file:") else source
        if name.startswith("//") or _SCHEME.match(name) or name.startswith(("/", "\\")):
            raise ConfigError(f"{where}: {what} {source!r} is a URI or an absolute path; only files inside the "
                              "package are allowed (a relative path such as resources/x.fmu)")
        path = (self.root / name).resolve()
        try:
            path.relative_to(self.root)
        except ValueError:
            raise ConfigError(f"{where}: {what} {source!r} leads outside the package; only files inside it are "
                              "allowed") from None
        if not path.is_file():
            raise ConfigError(f"{where}: {what} {source!r} not found in the package")
        return path

    def relative(self, file: Path) -> str:
        return file.relative_to(self.root).as_posix()


@dataclass
class _Edge:
    start: Node
    gain: float
    offset: float
    where: str


@dataclass
class Flattener:
    """Walks the system tree once, collecting components, connections between nodes and bound values, then
    joins them into the flat scenario (`result`)."""

    doc: Document
    package: Package
    components: dict[str, ComponentSpec] = field(default_factory=dict)
    renamed: dict[str, dict[str, str]] = field(default_factory=dict)   # component -> FMU name -> scenario name
    default_steps: list[float] = field(default_factory=list)
    hints: dict[str, float] = field(default_factory=dict)
    connectors: dict[str, dict[str, str]] = field(default_factory=dict)   # system path -> connector -> kind
    children: dict[str, dict[str, tuple[str, str]]] = field(default_factory=dict)   # system -> name -> (kind, path)
    edges: dict[Node, _Edge] = field(default_factory=dict)                # end node -> the connection into it
    bound: dict[str, list[tuple[int, str, Value]]] = field(default_factory=dict)   # component -> (depth, var, v)
    system_values: dict[Node, tuple[int, Value]] = field(default_factory=dict)

    def system(self, el: ET.Element, path: str, depth: int) -> None:
        doc = self.doc
        doc.check(el)
        doc.attr(el, "name", required=True)
        check_annotations(doc, el)
        self.connectors[path] = self._connectors(el)
        self.children[path] = {}
        for elements in el.findall("ssd:Elements", NS):
            doc.check(elements)
            for child in elements:
                doc.check(child)
                name = doc.attr(child, "name", required=True)
                if name in self.children[path]:
                    raise ConfigError(f"{doc.where(child)}: a second element named {name!r} in the same system; "
                                      "element names must be unique")
                flat = f"{path}.{name}" if path else name
                if flat in self.components or flat in self.connectors:
                    raise ConfigError(f"{doc.where(child)}: its flattened name {flat!r} is taken by another "
                                      "element")
                kind = "system" if tag(child) == "ssd:System" else "component"
                self.children[path][name] = (kind, flat)
                if kind == "system":
                    self.system(child, flat, depth + 1)
                else:
                    self.component(child, flat, depth + 1)
        for name, value in self._bindings(el):
            self._bind(path, name, value, depth)
        for conns in el.findall("ssd:Connections", NS):
            doc.check(conns)
            for c in conns:
                self._connection(c, path)

    def _connectors(self, el: ET.Element) -> dict[str, str]:
        out: dict[str, str] = {}
        for conns in el.findall("ssd:Connectors", NS):
            self.doc.check(conns)
            for c in conns:
                self.doc.check(c)
                name = self.doc.attr(c, "name", required=True)
                if name in out:
                    raise ConfigError(f"{self.doc.where(c)}: a second connector named {name!r}")
                out[name] = self.doc.attr(c, "kind", required=True, choices=KINDS)
                for t in c:
                    if tag(t) != "ssd:ConnectorGeometry":
                        self.doc.check(t)
        return out

    def _bindings(self, el: ET.Element) -> list[tuple[str, Value]]:
        """(name, value) of every ssd:ParameterBinding of `el`, in document order (a later one overrides)."""
        out: list[tuple[str, Value]] = []
        for bindings in el.findall("ssd:ParameterBindings", NS):
            self.doc.check(bindings)
            for b in bindings:
                out += binding_values(self.doc, b, self.package).items()
        return out

    def component(self, el: ET.Element, flat: str, depth: int) -> None:
        import fmpy

        doc = self.doc
        cwhere = doc.where(el)
        check_annotations(doc, el)
        type_ = doc.attr(el, "type", default=FMU_TYPE)
        if type_ != FMU_TYPE:
            raise ConfigError(f"{cwhere}: type {type_!r} is not an FMU ({FMU_TYPE}); only FMU components can run")
        fmu = self.package.file(doc.attr(el, "source", required=True), cwhere, "source")
        try:
            md = fmpy.read_model_description(str(fmu), validate=False)
        except Exception as exc:      # fmpy's errors for a damaged FMU are of many kinds
            raise ConfigError(f"{cwhere}: {fmu.name} is not a readable FMU: {exc}") from None
        causality = {v.name: v.causality for v in md.modelVariables}
        for name, kind in self._connectors(el).items():   # the package's description must be the FMU's
            if name not in causality:
                raise ConfigError(f"{cwhere}: connector {name!r} is not a variable of {fmu.name}"
                                  f"{did_you_mean(name, causality)}")
            if kind != causality[name]:
                raise ConfigError(f"{cwhere}: connector {name!r} is declared kind={kind!r}, but {fmu.name} has it "
                                  f"as causality {causality[name]!r}")
        if md.defaultExperiment is not None and md.defaultExperiment.stepSize:
            self.default_steps.append(float(md.defaultExperiment.stepSize))
        spec = ComponentSpec(name=flat, fmu=fmu, base_dir=fmu.parent, fmi_version=md.fmiVersion, where=cwhere)
        implementation = doc.attr(el, "implementation", default="any", choices=tuple(IMPLEMENTATIONS))
        spec.interface = IMPLEMENTATIONS[implementation]
        self.bound[flat] = [(depth, name, value) for name, value in self._bindings(el)]
        for ann in el.findall(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']", NS):
            hint = ann.find("osp:StepSizeHint", NS)
            if hint is not None:
                self.hints[flat] = doc.attr(hint, "value", kind=float, required=True)
        ours = el.find(f"ssd:Annotations/ssc:Annotation[@type='{COSIM_ANNOTATION}']/cosim:Component", NS)
        if ours is not None:
            _apply_options(spec, doc.attr(ours, "options", default="{}"), cwhere)
            self.renamed[flat] = {fmu_name: scen for scen, (fmu_name, _) in spec.map.items()}
        self.components[flat] = spec

    def _bind(self, system: str, name: str, value: Value, depth: int) -> None:
        """A value a system's binding gives `name` (its connector, or element.name inside it)."""
        if name in self.connectors[system]:
            node = (system, name)
            if node not in self.system_values or self.system_values[node][0] >= depth:
                self.system_values[node] = (depth, value)
            return
        inside = [c for c in self.children[system] if name.startswith(c + ".")]
        if not inside:
            known = [*self.connectors[system], *(f"{c}.*" for c in self.children[system])]
            raise ConfigError(f"{value.where}: parameter {name!r} names no connector of the system and no "
                              f"element inside it{did_you_mean(name, known)}")
        child = max(inside, key=len)
        kind, flat = self.children[system][child]
        rest = name[len(child) + 1:]
        if kind == "system":
            self._bind(flat, rest, value, depth)
        else:
            self.bound[flat].append((depth, rest, value))

    def _node(self, system: str, element: str | None, connector: str, where: str) -> Node:
        if element is None:
            if connector not in self.connectors[system]:
                raise ConfigError(f"{where}: the system has no connector {connector!r}"
                                  f"{did_you_mean(connector, self.connectors[system])}")
            return (system, connector)
        if element not in self.children[system]:
            raise ConfigError(f"{where}: no element {element!r} in the system{did_you_mean(element, self.children[system])}")
        kind, flat = self.children[system][element]
        if kind == "system" and connector not in self.connectors[flat]:
            raise ConfigError(f"{where}: system {element!r} has no connector {connector!r}"
                              f"{did_you_mean(connector, self.connectors[flat])}")
        return (flat, connector)

    def _connection(self, c: ET.Element, system: str) -> None:
        doc = self.doc
        doc.check(c)
        cw = doc.where(c)
        start = self._node(system, doc.attr(c, "startElement"), doc.attr(c, "startConnector", required=True), cw)
        end = self._node(system, doc.attr(c, "endElement"), doc.attr(c, "endConnector", required=True), cw)
        if doc.attr(c, "suppressUnitConversion", kind=bool, default=False):
            raise ConfigError(f"{cw}: suppressUnitConversion=\"true\" is not supported (units are checked; give the "
                              "connection an ssc:LinearTransformation that converts)")
        check_annotations(doc, c)
        gain, offset = 1.0, 0.0
        for lt in c.findall("ssc:LinearTransformation", NS):
            doc.check(lt)
            gain = doc.attr(lt, "factor", kind=float, default=1.0)
            offset = doc.attr(lt, "offset", kind=float, default=0.0)
        if end in self.edges:
            raise ConfigError(f"{cw}: {'.'.join(filter(None, end))} is already driven by "
                              f"{'.'.join(filter(None, self.edges[end].start))}; a connector takes one connection")
        self.edges[end] = _Edge(start, gain, offset, cw)

    def result(self) -> tuple[dict[str, ComponentSpec], list[dict[str, Any]], list[str]]:
        """The components with their parameters, the connections between FMU variables, and notes."""
        connections: list[dict[str, Any]] = []
        used: set[Node] = set()
        undriven: list[str] = []
        for end, edge in self.edges.items():
            if end[0] not in self.components:
                continue           # ends at a system connector: part of a chain traced from its far end
            start, gain, offset, seen = edge.start, edge.gain, edge.offset, {end}
            while start[0] not in self.components and start in self.edges and start not in seen:
                seen.add(start)
                prev = self.edges[start]
                start, gain, offset = prev.start, gain * prev.gain, gain * prev.offset + offset
            if start in seen:
                raise ConfigError(f"{edge.where}: the connections through system connectors form a loop")
            dst = f"{end[0]}.{self._name(end)}"
            if start[0] in self.components:
                conn: dict[str, Any] = {"from": f"{start[0]}.{self._name(start)}", "to": dst, "where": edge.where}
                if (gain, offset) != (1.0, 0.0):
                    conn.update(gain=gain, offset=offset)
                connections.append(conn)
            elif start in self.system_values:
                used.add(start)
                depth, value = self.system_values[start]
                if (gain, offset) != (1.0, 0.0):
                    if TYPES[type_name(value.kind)].kind != "float":
                        raise ConfigError(f"{edge.where}: a linear transformation applies to Real values; "
                                          f"{value.where} binds {value.kind}")
                    value = value._replace(value=gain * value.value + offset)
                self.bound[end[0]].append((depth, end[1], value))
            else:
                undriven.append(f"{dst} is connected to the system connector {'.'.join(filter(None, start))}, "
                                "which nothing drives and no binding sets: it keeps its start value")
        notes = undriven + [f"{'.'.join(filter(None, node))} = {v.value!r} is bound to a system connector that feeds no "
                 "component" for node, (_, v) in self.system_values.items() if node not in used]
        for name, spec in self.components.items():
            ordered = sorted(self.bound[name], key=lambda b: -b[0])      # stable: document order within a level
            rename = self.renamed.get(name, {})
            spec.parameters = {rename.get(var, var): value.value for _, var, value in ordered}
        return self.components, connections, notes

    def _name(self, node: Node) -> str:
        return self.renamed.get(node[0], {}).get(node[1], node[1])


def check_annotations(doc: Document, el: ET.Element) -> None:
    for anns in el.findall("ssd:Annotations", NS):
        doc.check(anns)
        for a in anns:
            doc.check(a)


def _apply_options(spec: ComponentSpec, text: str, where: str) -> None:
    """Set the options our export stored (COMPONENT_OPTIONS), checked as a scenario's would be."""
    try:
        options = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{where}: the {COSIM_ANNOTATION} options are not JSON: {exc}") from None
    if not isinstance(options, dict):
        raise ConfigError(f"{where}: the {COSIM_ANNOTATION} options are not a JSON object: {text!r}")
    unknown = set(options) - set(COMPONENT_OPTIONS)
    if unknown:
        raise ConfigError(f"{where}: unknown {COSIM_ANNOTATION} options {sorted(unknown)}; known: {COMPONENT_OPTIONS}")
    kinds = {"solver": (dict,), "validate": (bool,), "isolate": (bool, type(None)), "map": (dict,),
             "timeout": (int, float, type(None)), "event_mode": (bool, type(None)), "ticks": (dict,)}
    for key, allowed in kinds.items():
        if key in options and (not isinstance(options[key], allowed) or key == "timeout" and
                               isinstance(options[key], bool)):
            raise ConfigError(f"{where}: the {COSIM_ANNOTATION} option {key} = {options[key]!r} is not "
                              f"{' or '.join('null' if t is type(None) else t.__name__ for t in allowed)}")
    if not all(isinstance(v, str) or isinstance(v, list) and len(v) == 2 for v in options.get("map", {}).values()):
        raise ConfigError(f"{where}: the {COSIM_ANNOTATION} option map = {options['map']!r} is not a map of names "
                          "to 'name' or ['name', 'unit']")
    spec.interface = check_interface(options.get("interface", spec.interface), where)
    spec.solver = dict(options.get("solver", {}))
    spec.validate = bool(options.get("validate", True))
    spec.isolate = options.get("isolate")
    spec.timeout = options.get("timeout")
    spec.event_mode = options.get("event_mode")
    spec.ticks = parse_ticks(options.get("ticks", {}), f"{where}: the {COSIM_ANNOTATION} option ticks")
    spec.map = parse_map({k: v if isinstance(v, str) else {"name": v[0], **({"unit": v[1]} if v[1] else {})}
                          for k, v in options.get("map", {}).items()}, where)

