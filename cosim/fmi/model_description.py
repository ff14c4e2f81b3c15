"""An FMU's modelDescription.xml (as fmpy reads it) turned into what the engine uses: variables, interfaces and
capabilities.

FMI 3.0 types are mapped onto the type table of cosim.core.variables; an FMI 3.0 array becomes one scalar
Variable per element. FMPy's model_description.py is the reader; this module only translates.
"""
from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.core.component import Capabilities
from cosim.core.variables import TYPES, Variable, type_name
from cosim.fmi import archive


def _start_value(raw: Any, type_: str) -> Any:
    """A model description's start (or min/max) text as a value of the type; None stays None."""
    if raw is None:
        return None
    kind = TYPES[type_].kind
    try:
        if kind == "float":
            return float(raw)
        if kind in ("integer", "enumeration"):
            return int(raw)
        if kind == "boolean":
            return raw in (True, "true", "1", 1)
        if kind == "binary":
            return bytes.fromhex(str(raw).removeprefix("0x"))
    except (TypeError, ValueError):
        return raw
    return raw


def _items(sv: Any) -> tuple[tuple[str, int], ...]:
    """An Enumeration's (item name, value) pairs from its declared type."""
    declared = getattr(sv, "declaredType", None)
    return tuple((item.name, int(item.value)) for item in (getattr(declared, "items", None) or ()))


def _shape(sv: Any, by_vr: Mapping[int, Any], sizes: Mapping[int, int] | None = None) -> tuple[int, ...]:
    """The array's dimensions: fixed `start` sizes, or the value of the structural parameter named (its value
    in `sizes` when the user set it, else its start value)."""
    sizes = sizes or {}
    return tuple(int(d.start) if d.start is not None else
                 int(sizes.get(d.valueReference, by_vr[d.valueReference].start)) for d in sv.dimensions)


def read_variables(md: Any, is_fmi3: bool, sizes: Mapping[int, int] | None = None) -> dict[str, Variable]:
    """The model description's variables as cosim Variables (FMI 3 types mapped onto FMI 2 names).

    An FMI 3 array becomes one scalar Variable per element, `name[i]` (`name[i,j]` for 2-D, row-major,
    0-based), sharing the array's value reference; extra["element"] is the flat index, extra["size"]
    the number of elements.
    """
    out: dict[str, Variable] = {}
    by_vr = {sv.valueReference: sv for sv in md.modelVariables}
    for sv in md.modelVariables:
        type_ = type_name(sv.type)
        kind = TYPES[type_].kind
        unit = sv.unit or (sv.declaredType.unit if sv.declaredType is not None else None) or ""
        bounds = kind in ("float", "integer")
        common = dict(vr=sv.valueReference, type=type_, causality=sv.causality or "local",
                      variability=sv.variability or ("continuous" if kind == "float" else "discrete"), unit=unit,
                      description=sv.description or "", min=_start_value(sv.min, type_) if bounds else None,
                      max=_start_value(sv.max, type_) if bounds else None,
                      items=_items(sv) if kind == "enumeration" else ())
        extra = {"fmi_type": sv.type, "initial": sv.initial}
        if kind == "clock":
            extra["interval_variability"] = sv.intervalVariability
        if getattr(sv, "clocks", None):
            extra["clocks"] = [c.name for c in sv.clocks]
        if not (is_fmi3 and sv.dimensions):
            out[sv.name] = Variable(name=sv.name, start=_start_value(sv.start, type_), extra=extra, **common)
            continue
        shape = _shape(sv, by_vr, sizes)
        indices = list(itertools.product(*(range(n) for n in shape)))
        starts = str(sv.start).split() if sv.start is not None and kind != "string" else []
        if len(starts) == 1:
            starts *= len(indices)
        for k, index in enumerate(indices):
            name = f"{sv.name}[{','.join(map(str, index))}]"
            out[name] = Variable(name=name, start=_start_value(starts[k], type_) if k < len(starts) else None,
                                 extra={"fmi_type": sv.type, "initial": sv.initial, "element": k,
                                        "size": len(indices)}, **common)
    return out


def read_clocks(path: str | Path, variables: Mapping[str, Variable]) -> None:
    """Each Clock's intervalDecimal, shiftDecimal, intervalCounter, shiftCounter, resolution and priority into its
    extra (read from the XML: fmpy reads only intervalVariability)."""
    clocks = {v.vr: v for v in variables.values() if v.kind == "clock"}
    if not clocks:
        return
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for element in root.iter("Clock"):
        var = clocks.get(int(element.get("valueReference", -1)))
        if var is not None:
            for key, name, kind in (("interval", "intervalDecimal", float), ("shift", "shiftDecimal", float),
                                    ("interval_counter", "intervalCounter", int),
                                    ("shift_counter", "shiftCounter", int), ("resolution", "resolution", int),
                                    ("priority", "priority", int)):
                if element.get(name) is not None:
                    var.extra[key] = kind(element.get(name))


def interfaces(md: Any) -> list[str]:
    """The FMI interfaces an FMU offers, by their names in the standard."""
    return [label for label, iface in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange),
                                       ("scheduled execution", getattr(md, "scheduledExecution", None)))
            if iface is not None]


def unsupported_interface(name: str, path: str | Path, md: Any) -> str:
    """The message for an FMU with neither co-simulation nor model exchange."""
    if getattr(md, "scheduledExecution", None) is not None:
        return (f"component {name!r}: FMU {str(path)!r} offers FMI 3.0 scheduled execution only; load it with "
                "interface = \"scheduled-execution\" (or \"auto\")")
    return f"component {name!r}: FMU {str(path)!r} offers neither co-simulation nor model exchange"


def capabilities(md: Any, interface: str) -> Capabilities:
    """The capability flags of the FMU's `interface` ("co-simulation" or "model-exchange"), as one object
    that every wrapper (renaming, isolation) passes on whole."""
    is_fmi3 = md.fmiVersion.startswith("3")
    if interface == "scheduled-execution":   # the master activates partitions: any step, inputs held
        return Capabilities(can_get_set_state=bool(md.scheduledExecution.canGetAndSetFMUstate))
    if interface == "model-exchange":   # the integrator takes any step; inputs are held or interpolated over it
        return Capabilities(can_get_set_state=bool(md.modelExchange.canGetAndSetFMUstate),
                            can_interpolate_inputs=True)
    cs = md.coSimulation
    fixed = getattr(cs, "fixedInternalStepSize", None) if is_fmi3 else None
    return Capabilities(
        can_get_set_state=bool(cs.canGetAndSetFMUstate),
        # FMI 3.0 co-simulation dropped input derivatives (canInterpolateInputs): inputs are held
        can_interpolate_inputs=not is_fmi3 and bool(getattr(cs, "canInterpolateInputs", False)),
        max_output_derivative_order=int(getattr(cs, "maxOutputDerivativeOrder", 0) or 0),
        can_handle_variable_step=bool(getattr(cs, "canHandleVariableCommunicationStepSize", False)),
        fixed_internal_step=float(fixed) if fixed else None,
        might_return_early=bool(getattr(cs, "mightReturnEarlyFromDoStep", False)))


_DIRECTIONAL: dict[tuple, bool] = {}   # FMI 3.0 providesDirectionalDerivatives of an FMU file, by archive.identity


def provides_directional_derivatives(path: str | Path, md: Any) -> bool:
    """Whether the model-exchange interface declares directional derivatives: FMI 2.0 providesDirectionalDerivative,
    FMI 3.0 providesDirectionalDerivatives (read from the XML, once per file version: fmpy does not keep the 3.0
    attribute)."""
    if not md.fmiVersion.startswith("3"):
        return bool(getattr(md.modelExchange, "providesDirectionalDerivative", False))
    if Path(path).is_dir():   # an extracted FMU
        return _declares_directional(ET.parse(Path(path) / "modelDescription.xml").getroot())
    key = archive.identity(path)
    if key not in _DIRECTIONAL:
        with zipfile.ZipFile(path) as zf:
            _DIRECTIONAL[key] = _declares_directional(ET.fromstring(zf.read("modelDescription.xml")))
    return _DIRECTIONAL[key]


def _declares_directional(root: ET.Element) -> bool:
    me = root.find("ModelExchange")
    return me is not None and me.get("providesDirectionalDerivatives") in ("true", "1")


def declared_range(path: str | Path, var: Variable) -> tuple[float, float]:
    """min and max of a structural parameter as declared (read from the XML: fmpy keeps no min/max for the
    unsigned types); a size is never negative."""
    low, high = var.min, var.max
    if low is None or high is None:
        with zipfile.ZipFile(path) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        for element in root.iter():
            if element.get("name") == var.name and element.get("valueReference") == str(var.vr):
                low = float(element.get("min")) if low is None and element.get("min") else low
                high = float(element.get("max")) if high is None and element.get("max") else high
    return max(0.0, low if low is not None else 0.0), high if high is not None else math.inf


_VALIDATED: dict[tuple, list[str]] = {}    # fmpy's validation problems of an FMU file, by archive.identity
_DESCRIPTIONS: dict[tuple, Any] = {}       # fmpy's ModelDescription of an FMU file, by archive.identity


def read_description(path: str | Path) -> Any:
    """fmpy's ModelDescription of the FMU at `path` (not validated), parsed once per process for a file unchanged
    since (1-3 ms a parse, of a run's fixed cost of about 8 ms). Shared: read, never change it."""
    import fmpy

    key = archive.identity(path)
    if key not in _DESCRIPTIONS:
        _DESCRIPTIONS[key] = fmpy.read_model_description(str(path), validate=False)
    return _DESCRIPTIONS[key]


def validation_problems(path: Path) -> list[str]:
    """fmpy's validation of the FMU at `path`, made once per process for a file unchanged since: it parses every
    variable name with a grammar (0.1 s for a plant FMU, most of the cost of building the paper's loop, which a
    report or a sweep's checks build hundreds of times)."""
    from fmpy.validation import validate_fmu

    key = archive.identity(path)
    if key not in _VALIDATED:
        _VALIDATED[key] = [str(p) for p in validate_fmu(str(path))]
    return _VALIDATED[key]
