"""SSP parameter bindings: the values of an ``ssd:ParameterBinding`` (an inline ``ssv:ParameterSet`` or an
``.ssv`` file), renamed and transformed by its ``.ssm`` parameter mapping (inline or a file).

A binding gives names relative to the element that holds it; cosim.formats.ssp_import resolves them
(a component's variable, a system's connector, or ``element.name`` inside a system). Mapping rules (SSP 1.0):
an ``ssm:MappingEntry`` gives the value of parameter `source` to the name `target`, through an
``ssc:LinearTransformation`` (Real: factor * value + offset) or an ``ssc:*MappingTransformation`` table of
``ssc:MapEntry`` (Integer, Boolean, Enumeration); one source may feed several targets; parameters the mapping
does not name keep their own names.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any, NamedTuple

from cosim.core.errors import ConfigError, did_you_mean
from cosim.core.variables import TYPES, type_name
from cosim.formats.ssp_xml import NS, Document, tag

PARAMETER_SET = "application/x-ssp-parameter-set"
PARAMETER_MAPPING = "application/x-ssp-parameter-mapping"


class Value(NamedTuple):
    """One bound value: its SSP type (Real, Integer, ...), its value, and where it was written."""

    kind: str
    value: Any
    where: str


def binding_values(doc: Document, binding: ET.Element, package: Any) -> dict[str, Value]:
    """The values of one ssd:ParameterBinding by the names they bind (prefix and mapping applied).

    `package` resolves a file name written in `doc` to a path inside the package (ssp_import.Package)."""
    doc.check(binding)
    doc.attr(binding, "type", default=PARAMETER_SET, choices=(PARAMETER_SET,))
    doc.attr(binding, "sourceBase", default="SSD", choices=("SSD",))
    source = doc.attr(binding, "source")
    inline = binding.findall("ssd:ParameterValues", NS)
    if source is not None and inline:
        raise ConfigError(f"{doc.where(binding)}: both a source file and inline ssd:ParameterValues; give one")
    if source is not None:
        if source.startswith("#"):
            raise ConfigError(f"{doc.where(binding)}: source {source!r} (a fragment reference) is not supported")
        file = package.file(source, doc.where(binding), "parameter file")
        vdoc = Document.read(file, f"{package.label}/{package.relative(file)}")
        sets = [(vdoc, vdoc.root)]
        if tag(vdoc.root) != "ssv:ParameterSet":
            raise ConfigError(f"{vdoc.name}: the root element is {tag(vdoc.root)}, not ssv:ParameterSet")
    else:
        sets = []
        for pv in inline:
            doc.check(pv)
            sets += [(doc, ps) for ps in pv]
    values: dict[str, Value] = {}
    for sdoc, pset in sets:
        values.update(_parameter_set(sdoc, pset))
    prefix = doc.attr(binding, "prefix", default="")
    if prefix:      # prepended: a set of a gain's 'k' bound with prefix "Gain1." on the system sets Gain1.k
        values = {prefix + k: v for k, v in values.items()}
    mappings = binding.findall("ssd:ParameterMapping", NS)
    if len(mappings) > 1:
        raise ConfigError(f"{doc.where(mappings[1])}: a parameter binding takes one ssd:ParameterMapping")
    if mappings:
        values = _mapped(doc, mappings[0], values, package)
    return values


def _parameter_set(doc: Document, pset: ET.Element) -> dict[str, Value]:
    doc.check(pset)
    values: dict[str, Value] = {}
    for params in pset.findall("ssv:Parameters", NS):
        doc.check(params)
        for p in params:
            doc.check(p)
            name = doc.attr(p, "name", required=True)
            typed = [c for c in p if tag(c) != "ssv:Annotations"]
            if len(typed) != 1:
                raise ConfigError(f"{doc.where(p)}: a parameter holds exactly one value element (ssv:Real, "
                                  f"ssv:Integer, ...), not {len(typed)}")
            values[name] = _value(doc, typed[0], name)
    return values


def _value(doc: Document, el: ET.Element, name: str) -> Value:
    kind = tag(el).partition(":")[2]
    family = TYPES[type_name(kind)].kind
    where = doc.where(el)
    if kind == "Enumeration":
        raw = doc.attr(el, "value", required=True)      # an Enumeration value is its item name
        return Value(kind, raw, where)
    if family == "binary":
        raw = doc.attr(el, "value", required=True)
        try:
            return Value(kind, bytes.fromhex(raw), where)
        except ValueError:
            raise ConfigError(f"{where}: parameter {name!r}: value={raw!r} is not hexadecimal binary data") from None
    reader = {"float": float, "integer": int, "boolean": bool, "string": str}[family]
    return Value(kind, doc.attr(el, "value", kind=reader, required=True), where)


def _mapped(doc: Document, mapping: ET.Element, values: dict[str, Value], package: Any) -> dict[str, Value]:
    """`values` renamed and transformed by an ssd:ParameterMapping (inline or an .ssm file)."""
    doc.check(mapping)
    doc.attr(mapping, "type", default=PARAMETER_MAPPING, choices=(PARAMETER_MAPPING,))
    doc.attr(mapping, "sourceBase", default="SSD", choices=("SSD",))
    source = doc.attr(mapping, "source")
    inline = mapping.findall("ssm:ParameterMapping", NS)
    if (source is None) == (not inline):
        raise ConfigError(f"{doc.where(mapping)}: give the mapping as a source file or inline "
                          "ssm:ParameterMapping (one of them)")
    if source is not None:
        file = package.file(source, doc.where(mapping), "parameter mapping")
        mdoc = Document.read(file, f"{package.label}/{package.relative(file)}")
        root = mdoc.root
        if tag(root) != "ssm:ParameterMapping":
            raise ConfigError(f"{mdoc.name}: the root element is {tag(root)}, not ssm:ParameterMapping")
    else:
        mdoc, root = doc, inline[0]
    mdoc.check(root)
    out = dict(values)
    mapped: dict[str, Value] = {}
    for entry in root.findall("ssm:MappingEntry", NS):
        mdoc.check(entry)
        src = mdoc.attr(entry, "source", required=True)
        target = mdoc.attr(entry, "target", required=True)
        if mdoc.attr(entry, "suppressUnitConversion", kind=bool, default=False):
            raise ConfigError(f"{mdoc.where(entry)}: suppressUnitConversion=\"true\" is not supported")
        if src not in values:
            raise ConfigError(f"{mdoc.where(entry)}: source {src!r} is not a parameter of the binding's parameter "
                              f"set{did_you_mean(src, values)}")
        out.pop(src, None)
        mapped[target] = _transformed(mdoc, entry, values[src])
    out.update(mapped)
    return out


def _transformed(doc: Document, entry: ET.Element, value: Value) -> Value:
    transforms = [c for c in entry if tag(c) != "ssm:Annotations"]
    if not transforms:
        return value
    if len(transforms) > 1:
        raise ConfigError(f"{doc.where(transforms[1])}: a mapping entry takes one transformation")
    t = transforms[0]
    doc.check(t)
    family = TYPES[type_name(value.kind)].kind
    if tag(t) == "ssc:LinearTransformation":
        if family != "float":
            raise ConfigError(f"{doc.where(t)}: a linear transformation maps Real values, not {value.kind}")
        factor = doc.attr(t, "factor", kind=float, default=1.0)
        offset = doc.attr(t, "offset", kind=float, default=0.0)
        return Value(value.kind, factor * value.value + offset, doc.where(t))
    expected = {"ssc:IntegerMappingTransformation": ("integer", int),
                "ssc:BooleanMappingTransformation": ("boolean", bool),
                "ssc:EnumerationMappingTransformation": ("enumeration", str)}[tag(t)]
    if family != expected[0] and not (expected[0] == "enumeration" and value.kind == "Enumeration"):
        raise ConfigError(f"{doc.where(t)}: {tag(t)} maps {expected[0]} values, not {value.kind}")
    table = {}
    for e in t:
        doc.check(e)
        table[doc.attr(e, "source", kind=expected[1], required=True)] = doc.attr(e, "target", kind=expected[1],
                                                                                 required=True)
    if value.value not in table:
        raise ConfigError(f"{doc.where(t)}: no ssc:MapEntry for the value {value.value!r} (from {value.where})")
    return Value(value.kind, table[value.value], doc.where(t))
