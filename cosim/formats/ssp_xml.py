"""SSP files read strictly: every element and attribute is known or refused, with the file and line it is on.

An SSP file from another tool may hold what this engine does not run (signal dictionaries, mapping
transformations on connections, ...). Ignoring such an element silently would run a different system than
the file describes, so `check` refuses anything not listed in `SCHEMA` by name and line, and the typed
attribute getters turn a malformed number, boolean or keyword into an error naming element and attribute.
Presentation (geometry, graphical elements) and the annotations of other tools are read and have no effect.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any
from xml.parsers import expat

from cosim.core.errors import ConfigError, did_you_mean

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "cosim": "https://github.com/exo-cosim/ssp-annotations"}
_PREFIX = {uri: p for p, uri in NS.items()}
BASE = {"id", "description"}                     # ssc:ABaseElement / TElement attributes, no effect on a run
PRESENTATION = {"ssd:ElementGeometry", "ssd:ConnectorGeometry", "ssd:ConnectionGeometry", "ssd:SystemGeometry",
                "ssd:GraphicalElements"}
TYPES = {"ssc:Real", "ssc:Integer", "ssc:Boolean", "ssc:String", "ssc:Enumeration", "ssc:Binary"}
HEADER = BASE | {"version", "name", "author", "fileversion", "copyright", "license", "generationTool",
                 "generationDateAndTime"}
MAP_TRANSFORMS = {"ssc:BooleanMappingTransformation", "ssc:IntegerMappingTransformation",
                  "ssc:EnumerationMappingTransformation"}

# element -> (its attributes, its children); what is listed is read (or, for PRESENTATION and other tools'
# annotations, has no effect by the standard), anything else is refused by `check`
SCHEMA: dict[str, tuple[set[str], set[str]]] = {
    "ssd:SystemStructureDescription": (HEADER, {"ssd:System", "ssd:Enumerations", "ssd:Units",
                                                "ssd:DefaultExperiment", "ssd:Annotations"}),
    "ssd:System": (BASE | {"name"}, {"ssd:Connectors", "ssd:ParameterBindings", "ssd:Elements", "ssd:Connections",
                                     "ssd:Annotations"} | PRESENTATION),
    "ssd:Component": (BASE | {"name", "type", "source", "implementation"},
                      {"ssd:Connectors", "ssd:ParameterBindings", "ssd:Annotations"} | PRESENTATION),
    "ssd:Elements": (set(), {"ssd:Component", "ssd:System"}),
    "ssd:Connectors": (set(), {"ssd:Connector"}),
    "ssd:Connector": (BASE | {"name", "kind"}, TYPES | {"ssd:ConnectorGeometry", "ssd:Annotations"}),
    "ssd:Connections": (set(), {"ssd:Connection"}),
    "ssd:Connection": (BASE | {"startElement", "startConnector", "endElement", "endConnector",
                               "suppressUnitConversion"},
                       {"ssc:LinearTransformation", "ssd:ConnectionGeometry", "ssd:Annotations"}),
    "ssd:ParameterBindings": (set(), {"ssd:ParameterBinding"}),
    "ssd:ParameterBinding": (BASE | {"type", "source", "sourceBase", "prefix"},
                             {"ssd:ParameterValues", "ssd:ParameterMapping", "ssd:Annotations"}),
    "ssd:ParameterValues": (set(), {"ssv:ParameterSet"}),
    "ssd:ParameterMapping": (BASE | {"type", "source", "sourceBase"}, {"ssm:ParameterMapping"}),
    "ssd:DefaultExperiment": (BASE | {"startTime", "stopTime"}, {"ssd:Annotations"}),
    "ssd:Annotations": (set(), {"ssc:Annotation"}),
    "ssd:Units": (set(), {"ssc:Unit"}),
    "ssd:Enumerations": (set(), {"ssc:Enumeration"}),
    "ssv:ParameterSet": (HEADER, {"ssv:Parameters", "ssv:Units", "ssv:Enumerations", "ssv:Annotations"}),
    "ssv:Parameters": (set(), {"ssv:Parameter"}),
    "ssv:Parameter": (BASE | {"name"}, {"ssv:Real", "ssv:Integer", "ssv:Boolean", "ssv:String", "ssv:Enumeration",
                                        "ssv:Binary", "ssv:Float64", "ssv:Float32", "ssv:Int8", "ssv:UInt8",
                                        "ssv:Int16", "ssv:UInt16", "ssv:Int32", "ssv:UInt32", "ssv:Int64",
                                        "ssv:UInt64", "ssv:Annotations"}),
    "ssv:Units": (set(), {"ssc:Unit"}),
    "ssv:Enumerations": (set(), {"ssc:Enumeration"}),
    "ssv:Annotations": (set(), {"ssc:Annotation"}),
    "ssm:ParameterMapping": (HEADER, {"ssm:MappingEntry", "ssm:Annotations"}),
    "ssm:MappingEntry": (BASE | {"source", "target", "suppressUnitConversion"},
                         {"ssc:LinearTransformation", "ssm:Annotations"} | MAP_TRANSFORMS),
    "ssm:Annotations": (set(), {"ssc:Annotation"}),
    "ssc:LinearTransformation": (BASE | {"factor", "offset"}, set()),
    **{t: (BASE, {"ssc:MapEntry"}) for t in MAP_TRANSFORMS},
    "ssc:MapEntry": (BASE | {"source", "target"}, set()),
}


class Document:
    """One parsed SSP file: its root, the line of every element, and the name errors give it."""

    def __init__(self, data: bytes, name: str) -> None:
        self.name = name
        self.lines: dict[ET.Element, int] = {}
        self.root = self._parse(data)

    @classmethod
    def read(cls, file: Path, name: str) -> Document:
        return cls(file.read_bytes(), name)

    def _parse(self, data: bytes) -> ET.Element:
        parser = expat.ParserCreate(namespace_separator=" ")
        builder = ET.TreeBuilder()

        def start(tag: str, attrs: dict[str, str]) -> None:
            self.lines[builder.start(_qname(tag), {_qname(k): v for k, v in attrs.items()})] = \
                parser.CurrentLineNumber

        def doctype(*_: Any) -> None:     # an SSP file needs no DTD; entities are how XML bombs work
            raise ConfigError(f"{self.name}: line {parser.CurrentLineNumber}: a DOCTYPE (DTD) is not allowed in "
                              "an SSP file")

        parser.StartElementHandler = start
        parser.EndElementHandler = lambda tag: builder.end(_qname(tag))
        parser.StartDoctypeDeclHandler = doctype
        try:
            parser.Parse(data, True)
            return builder.close()
        except expat.ExpatError as exc:
            raise ConfigError(f"{self.name}: not well-formed XML: {exc}") from None

    def where(self, el: ET.Element) -> str:
        """'file: line 12: <ssd:Component name="a">' for messages."""
        name = el.get("name")
        return f"{self.name}: line {self.lines.get(el, '?')}: <{tag(el)}{f' name={name!r}' if name else ''}>"

    def check(self, el: ET.Element) -> None:
        """`el`'s attributes and children against SCHEMA (an annotation's content is the annotating tool's)."""
        t = tag(el)
        if t == "ssc:Annotation":
            self.attr(el, "type", required=True)
            return
        if t in ("ssc:Unit", "ssc:Enumeration") or t in TYPES and t != "ssc:Real":
            return      # declarations and connector types: read where they matter
        attrs, children = SCHEMA.get(t, (None, None)) if t != "ssc:Real" else (BASE | {"unit"}, {"ssc:Unit"})
        if attrs is None:
            raise ConfigError(f"{self.where(el)}: element {t} is not supported")
        for a in el.attrib:
            name = _short(a)
            if name not in attrs and not a.startswith("{http://www.w3.org/"):
                raise ConfigError(f"{self.where(el)}: attribute {name!r} of {t} is not supported"
                                  f"{did_you_mean(name, sorted(attrs))}")
        for child in el:
            c = tag(child)
            if c not in children:
                raise ConfigError(f"{self.where(child)}: element {c} is not supported inside {t}"
                                  + (f" (here: {', '.join(sorted(children))})" if children else ""))

    def attr(self, el: ET.Element, name: str, kind: Any = str, required: bool = False, default: Any = None,
             choices: tuple[str, ...] = ()) -> Any:
        """Attribute `name` of `el` as `kind` (str, float, int, bool), checked; `default` when absent."""
        raw = el.get(name)
        if raw is None:
            if required:
                raise ConfigError(f"{self.where(el)}: attribute {name!r} is missing (required)")
            return default
        if choices and raw not in choices:
            raise ConfigError(f"{self.where(el)}: {name}={raw!r} is not one of {', '.join(choices)}"
                              f"{did_you_mean(raw, choices)}")
        if kind is str:
            return raw
        if kind is bool:
            value = {"true": True, "false": False, "1": True, "0": False}.get(raw.strip())
            if value is None:
                raise ConfigError(f"{self.where(el)}: {name}={raw!r} is not a boolean (true or false)")
            return value
        try:
            value = kind(raw.strip())
        except ValueError:
            raise ConfigError(f"{self.where(el)}: {name}={raw!r} is not {'an integer' if kind is int else 'a number'}")\
                from None
        if kind is float and not math.isfinite(value):
            raise ConfigError(f"{self.where(el)}: {name}={raw!r} is not a finite number")
        return value


def tag(el: ET.Element) -> str:
    """'{uri}Local' -> 'ssd:Local' (the prefix SSP uses for the namespace), or the tag as it is."""
    uri, _, local = el.tag[1:].partition("}") if el.tag.startswith("{") else ("", "", el.tag)
    return f"{_PREFIX[uri]}:{local}" if uri in _PREFIX else el.tag


def _qname(name: str) -> str:
    uri, sep, local = name.partition(" ")
    return f"{{{uri}}}{local}" if sep else name


def _short(attr: str) -> str:
    return attr.rpartition("}")[2]
