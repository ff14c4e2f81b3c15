"""Co-simulation FMUs (FMI 2.0 and 3.0) as components, loaded, validated and driven through fmpy.

The fast path calls the shared library's functions directly (fmpy has already declared their
argument types), with value-reference and value arrays allocated once per reader or writer.
"""
from __future__ import annotations

import ctypes
import itertools
import math
import weakref
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.fmi import archive
from cosim.core.component import STATUS, Buffer, Capabilities, Component, Fetch, Flush
from cosim.core.errors import ComponentError, ConfigError, FMUError, SimulationTerminated
from cosim.core.variables import TYPES, Variable, convert, type_name


_ZERO = {"float": 0.0, "integer": 0, "enumeration": 0, "boolean": False, "string": "", "binary": b"",
         "clock": False}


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


def _variables(md: Any, is_fmi3: bool, sizes: Mapping[int, int] | None = None) -> dict[str, Variable]:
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
        if not (is_fmi3 and sv.dimensions):
            out[sv.name] = Variable(name=sv.name, start=_start_value(sv.start, type_),
                                    extra={"fmi_type": sv.type, "initial": sv.initial}, **common)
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


def interfaces(md: Any) -> list[str]:
    """The FMI interfaces an FMU offers, by their names in the standard."""
    return [label for label, iface in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange),
                                       ("scheduled execution", getattr(md, "scheduledExecution", None)))
            if iface is not None]


def unsupported_interface(name: str, path: str | Path, md: Any) -> str:
    """The message for an FMU with neither co-simulation nor model exchange."""
    if getattr(md, "scheduledExecution", None) is not None:
        return (f"component {name!r}: FMU {str(path)!r} offers FMI 3.0 scheduled execution only; scheduled "
                "execution is not supported (cosim runs co-simulation and model-exchange FMUs)")
    return f"component {name!r}: FMU {str(path)!r} offers neither co-simulation nor model exchange"


_fmi2_routes: weakref.WeakValueDictionary[int, "FMUComponent"] = weakref.WeakValueDictionary()
_fmi2_tokens = itertools.count(1)
_fmi2_logger: Any = None


def _route_fmi2_log(env: int | None, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    comp = _fmi2_routes.get(env or 0)
    if comp is not None:
        comp._logged(status, f"[{STATUS[status] if 0 <= status < len(STATUS) else status}] "
                             f"{(message or b'').decode('utf-8', 'replace')}")


def _fmi2_callbacks(comp: "FMUComponent") -> Any:
    """FMI 2 callbacks whose logger routes each message to its component by componentEnvironment.

    One logger function serves the whole process: fmpy's native proxy (which formats printf-style
    arguments) remembers only the last logger registered, so that logger must never change or die.
    """
    global _fmi2_logger
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    if _fmi2_logger is None:
        _fmi2_logger = fmi2CallbackLoggerTYPE(_route_fmi2_log)
    token = next(_fmi2_tokens)
    _fmi2_routes[token] = comp
    cb = fmi2CallbackFunctions()
    cb.logger = _fmi2_logger
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = token
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    except Exception:
        pass
    return cb


class FMUComponent(Component):
    """A co-simulation FMU (model-exchange ones: cosim.fmi.model_exchange.MEComponent).

    Parameters and start values given at construction are applied before initialisation.
    Every resource (extracted folder, library, instance) is released by ``free``.
    """

    interface = "co-simulation"

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, logging: bool = False) -> None:
        import fmpy
        from fmpy.validation import validate_fmu

        self.name = name
        self.path = Path(path)
        self._fmu = None
        self._unzipdir: str | None = None
        self._log: deque[str] = deque(maxlen=20)
        self._warnings: list = [0, ""]    # how many Warning messages the FMU logged, and the last one
        self._logging = logging
        archive.check_archive(self.path, name)
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as exc:
            raise FMUError(f"component {name!r}: cannot read modelDescription.xml of {str(self.path)!r}: {exc}") from None
        if md.coSimulation is None and md.modelExchange is None:
            raise FMUError(self._missing_interface(md))
        if validate:
            problems = validate_fmu(str(self.path))
            if problems:
                raise FMUError(f"component {name!r}: FMU {str(self.path)!r} fails validation:\n  - "
                               + "\n  - ".join(str(p) for p in problems))
        iface = md.coSimulation if self.interface == "co-simulation" else md.modelExchange
        if iface is None:
            raise FMUError(self._missing_interface(md))
        self.model_description = md
        self.fmi_version = md.fmiVersion
        self.is_fmi3 = md.fmiVersion.startswith("3")
        self._interface = iface
        self._read_capabilities(iface)
        self._variables = _variables(md, self.is_fmi3)
        self._sizes: dict[int, int] = {}     # structural parameters set by the user: vr -> value (array sizes)
        self._arrays: dict[int, list] = {}   # vr -> every element's value as last set (start values at first)
        self._reset_arrays()
        self._pending: dict[str, Any] = {}
        if parameters:
            self.set(parameters)

    def _missing_interface(self, md: Any) -> str:
        if md.coSimulation is None and md.modelExchange is None:
            return unsupported_interface(self.name, self.path, md)
        return (f"component {self.name!r}: FMU {str(self.path)!r} offers model exchange only; load it with "
                "interface = \"model-exchange\" (or \"auto\") to run it through an integrator")

    def _read_capabilities(self, cs: Any) -> None:
        fixed = getattr(cs, "fixedInternalStepSize", None) if self.is_fmi3 else None
        self.capabilities = Capabilities(
            can_get_set_state=bool(cs.canGetAndSetFMUstate),
            # FMI 3.0 co-simulation dropped input derivatives (canInterpolateInputs): inputs are held
            can_interpolate_inputs=not self.is_fmi3 and bool(getattr(cs, "canInterpolateInputs", False)),
            max_output_derivative_order=int(getattr(cs, "maxOutputDerivativeOrder", 0) or 0),
            can_handle_variable_step=bool(getattr(cs, "canHandleVariableCommunicationStepSize", False)),
            fixed_internal_step=float(fixed) if fixed else None,
            might_return_early=bool(getattr(cs, "mightReturnEarlyFromDoStep", False)))

    def _fmpy_class(self) -> type:
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave if self.is_fmi3 else FMU2Slave

    @property
    def variables(self) -> dict[str, Variable]:
        return self._variables

    # lifecycle -----------------------------------------------------------------------------------
    def instantiate(self) -> None:
        md = self.model_description
        identifier = self._interface.modelIdentifier
        archive.check_binary(self.path, md.fmiVersion, identifier, self.name)
        self._reset_arrays()
        self._unzipdir = archive.extract(self.path, self.name)
        try:
            guid = md.instantiationToken if self.is_fmi3 else md.guid
            try:
                self._fmu = self._fmpy_class()(guid=guid, unzipDirectory=self._unzipdir, modelIdentifier=identifier,
                                               instanceName=self.name)
            except Exception as exc:
                binaries = sorted(p.name for p in Path(self._unzipdir, "binaries").glob("*")) \
                    if Path(self._unzipdir, "binaries").is_dir() else []
                raise FMUError(f"component {self.name!r}: cannot load the binary of {str(self.path)!r} for this "
                               f"platform ({exc}); the FMU has binaries for: {', '.join(binaries) or 'none'}") from None
            self._instantiate_instance()
        except BaseException:
            self.free()
            raise
        self.dll = self._fmu.dll
        self.instance = self._fmu.component

    def _instantiate_instance(self) -> None:
        if self.is_fmi3:
            def log(env, status, category, message):  # noqa: ANN001
                self._logged(status, f"[{STATUS[status] if status < len(STATUS) else status}] "
                                     f"{(message or b'').decode('utf-8', 'replace')}")

            try:
                self._fmu.instantiate(loggingOn=self._logging, logMessage=log)
            except Exception as exc:
                raise FMUError(f"component {self.name!r}: fmi3InstantiateCoSimulation failed ({exc}); "
                               f"FMU log: {self.log_tail()}") from None
        else:
            cb = _fmi2_callbacks(self)
            self._callbacks = cb
            try:
                self._fmu.instantiate(callbacks=cb, loggingOn=self._logging)
            except Exception as exc:
                raise FMUError(f"component {self.name!r}: fmi2Instantiate failed ({exc}); "
                               f"FMU log: {self.log_tail()}") from None

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._start_time, self._stop_time = start_time, stop_time
        if not self.is_fmi3:
            self._call("setupExperiment", startTime=start_time, stopTime=stop_time)

    def _apply_pending(self) -> None:
        """Values set before instantiation: FMI 3.0 structural parameters first, in configuration mode
        (enterConfigurationMode / exitConfigurationMode), then the others in the instantiated state."""
        pending, self._pending = self._pending, {}
        structural = {n: v for n, v in pending.items() if self.variable(n).causality == "structuralParameter"}
        if structural and self.is_fmi3:
            self._call("enterConfigurationMode")
            self._apply(structural)
            self._call("exitConfigurationMode")
            pending = {n: v for n, v in pending.items() if n not in structural}
        if pending:
            self._apply(pending)

    def enter_initialization(self) -> None:
        self._apply_pending()
        if self.is_fmi3:
            self._call("enterInitializationMode", startTime=self._start_time, stopTime=self._stop_time)
        else:
            self._call("enterInitializationMode")

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode")

    def do_step(self, t: float, h: float) -> None:
        if self._fmu is None:
            raise ComponentError(f"component {self.name!r} is not instantiated", component=self.name)
        self.stepper()(t, h)

    def terminate(self) -> None:
        if self._fmu is not None and self._fmu.component:
            self._call("terminate")

    def free(self) -> None:
        fmu, self._fmu = getattr(self, "_fmu", None), None
        if fmu is not None:
            try:
                if fmu.component:
                    fmu.freeInstance()
                else:
                    fmu.freeLibrary()
            except Exception:
                pass
        if getattr(self, "_unzipdir", None) is not None:
            archive.remove(self._unzipdir)
            self._unzipdir = None

    def __del__(self) -> None:
        self.free()

    def _logged(self, status: int, text: str) -> None:
        self._log.append(text)
        if status == 1:
            self._warnings[0] += 1
            self._warnings[1] = text

    def warnings_note(self) -> str | None:
        """A one-line summary of the warnings the FMU logged during the run, or None if there were none."""
        count, last = self._warnings
        if not count:
            return None
        return (f"component {self.name!r} logged {count} warning{'s' if count > 1 else ''}; the last: {last}")

    def log_tail(self) -> str:
        """The FMU's most recent log messages, for error reports."""
        return " | ".join(self._log) if self._log else "(no messages)"

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        if self._fmu is None:
            raise ComponentError(f"component {self.name!r} is not instantiated", component=self.name)
        try:
            return getattr(self._fmu, method)(*args, **kwargs)
        except Exception as exc:
            raise ComponentError(f"component {self.name!r}: {method} failed ({exc}); FMU log: {self.log_tail()}",
                                 component=self.name) from None

    # values: slow path ---------------------------------------------------------------------------
    def _reset_arrays(self) -> None:
        """Back to the start values (in place: writers hold these lists)."""
        for var in self._variables.values():
            if "size" in var.extra:
                values = self._arrays.setdefault(var.vr, [None] * var.extra["size"])
                values[var.extra["element"]] = _ZERO[var.kind] if var.start is None else var.start

    @staticmethod
    def _offsets(vars_: Sequence[Variable]) -> tuple[dict[int, int], int]:
        """Each distinct value reference's offset in one get/set of all of them (arrays whole), and the total."""
        offsets: dict[int, int] = {}
        total = 0
        for v in vars_:
            if v.vr not in offsets:
                offsets[v.vr] = total
                total += v.extra.get("size", 1)
        return offsets, total

    def _by_type(self, names: Sequence[str]) -> dict[str, list[Variable]]:
        groups: dict[str, list[Variable]] = {}
        for n in names:
            var = self.variable(n)
            groups.setdefault(var.type, []).append(var)
        return groups

    def _function(self, verb: str, type_: str) -> str:
        """The fmpy method that gets or sets variables of `type_` (getInt64 for an FMI 3.0 Enumeration)."""
        info = TYPES[type_]
        suffix = info.call3 if self.is_fmi3 else info.call2
        if suffix is None or info.kind == "clock":
            raise ConfigError(f"component {self.name!r}: {type_} variables are not supported "
                              f"{'in FMI 2.0' if suffix is None else 'by this master (clocks need event mode)'}")
        return verb + suffix

    @staticmethod
    def _normalised(kind: str, values: Sequence[Any]) -> list:
        """Values as the master hands them on: str for String (FMI 2.0 gives bytes), bool for Boolean."""
        if kind == "string":
            return [v.decode("utf-8", "replace") if isinstance(v, bytes) else v for v in values]
        if kind == "boolean":
            return [bool(v) for v in values]
        return list(values)

    def get(self, names: Sequence[str]) -> list:
        values: dict[str, Any] = {}
        for key, vars_ in self._by_type(names).items():
            vrs = [v.vr for v in vars_]
            fn = self._function("get", key)
            if any("size" in v.extra for v in vars_):
                offsets, total = self._offsets(vars_)
                got = self._call(fn, list(offsets), total)
                for v in vars_:
                    values[v.name] = got[offsets[v.vr] + v.extra.get("element", 0)]
                continue
            got = self._normalised(TYPES[key].kind, self._call(fn, vrs))
            for v, x in zip(vars_, got):
                values[v.name] = x
        return [values[n] for n in names]

    def set(self, values: Mapping[str, Any]) -> None:
        structural = {n: v for n, v in values.items() if self.variable(n).causality == "structuralParameter"}
        if structural:
            self._resize(structural)
        for n in values:
            if self.variable(n).variability == "constant":
                raise ConfigError(f"component {self.name!r}: {n!r} is a constant and cannot be set")
        converted = {}
        for n, v in values.items():
            var = self.variable(n)
            self._function("set", var.type)
            converted[n] = convert(v, var, bounds=False)
        if self._fmu is None:
            self._pending.update(converted)
        else:
            self._apply(converted)

    def _resize(self, values: Mapping[str, Any]) -> None:
        """Structural parameters are set before the run only (in configuration mode, FMI 3.0); the arrays
        they size get their new number of elements at once, so names such as y[4] exist from here on."""
        for n, value in values.items():
            var = self.variable(n)
            if self._fmu is not None:
                raise ConfigError(f"component {self.name!r}: {n!r} is a structural parameter: it can only be set "
                                  "before the run (it is set in configuration mode, before initialisation)")
            if var.variability not in ("fixed", "tunable"):
                raise ConfigError(f"component {self.name!r}: structural parameter {n!r} is {var.variability} "
                                  "and cannot be set")
            low, high = self._declared_range(var)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) \
                    or not low <= value <= high:
                raise ConfigError(f"component {self.name!r}: structural parameter {n!r} = {value!r} must be a whole "
                                  f"number in [{low:g}, {high:g}]")
            self._sizes[var.vr] = int(value)
        self._variables = _variables(self.model_description, self.is_fmi3, self._sizes)
        self._arrays = {}
        self._reset_arrays()
        self._pending = {n: v for n, v in self._pending.items() if n in self._variables}

    def _declared_range(self, var: Variable) -> tuple[float, float]:
        """min and max of a structural parameter as declared (read from the XML: fmpy keeps no min/max for the
        unsigned types); a size is never negative."""
        import xml.etree.ElementTree as ET
        import zipfile

        low, high = var.min, var.max
        if low is None or high is None:
            with zipfile.ZipFile(self.path) as zf:
                root = ET.fromstring(zf.read("modelDescription.xml"))
            for element in root.iter():
                if element.get("name") == var.name and element.get("valueReference") == str(var.vr):
                    low = float(element.get("min")) if low is None and element.get("min") else low
                    high = float(element.get("max")) if high is None and element.get("max") else high
        return max(0.0, low if low is not None else 0.0), high if high is not None else math.inf

    def _apply(self, values: Mapping[str, Any]) -> None:
        for key, vars_ in self._by_type(list(values)).items():
            fn = self._function("set", key)
            if any("size" in v.extra for v in vars_):
                self._apply_arrays(fn, vars_, values)
                continue
            self._call(fn, [v.vr for v in vars_], [values[v.name] for v in vars_])

    def _apply_arrays(self, fn: str, vars_: Sequence[Variable], values: Mapping[str, Any]) -> None:
        """Set array elements: each array whole, its other elements as last set (the FMU never changes
        its own inputs and parameters, and a get is not allowed before initialisation)."""
        segments: dict[int, list] = {}
        for v in vars_:
            if "size" in v.extra:
                segment = segments.setdefault(v.vr, list(self._arrays[v.vr]))
                segment[v.extra["element"]] = values[v.name]
            else:
                segments[v.vr] = [values[v.name]]
        self._call(fn, list(segments), [x for segment in segments.values() for x in segment])
        for vr, segment in segments.items():
            if vr in self._arrays:
                self._arrays[vr][:] = segment

    # values: fast path -------------------------------------------------------------------------------
    def _real_vrs(self, names: Sequence[str], what: str) -> ctypes.Array:
        vrs = []
        for n in names:
            var = self.variable(n)
            if var.type != "Float64":
                raise ConfigError(f"component {self.name!r}: {what} of {n!r} ({var.type}) "
                                  "is only supported for Float64 (Real) variables")
            vrs.append(var.vr)
        return (ctypes.c_uint * len(vrs))(*vrs)

    def _typed_vrs(self, names: Sequence[str], what: str) -> tuple[str, ctypes.Array]:
        """The one type of `names` (a reader or writer moves one type) and their value references."""
        vars_ = [self.variable(n) for n in names]
        types = sorted({v.type for v in vars_})
        if len(types) > 1:
            raise ConfigError(f"component {self.name!r}: {what} mixes the types {', '.join(types)}; "
                              "a reader or writer moves variables of one type")
        type_ = types[0] if types else "Float64"
        self._function("get" if what == "reading" else "set", type_)
        return type_, (ctypes.c_uint * len(vars_))(*(v.vr for v in vars_))

    def _slow_reader(self, type_: str, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        """String and Binary: a list refreshed through fmpy (values are Python objects, not C numbers)."""
        kind, fn, vrs = TYPES[type_].kind, self._function("get", type_), [self.variable(n).vr for n in names]
        buf: list = [_ZERO[kind]] * len(names)

        def fetch() -> None:
            buf[:] = self._normalised(kind, self._call(fn, vrs))
        return buf, fetch

    def _slow_writer(self, type_: str, names: Sequence[str]) -> tuple[Buffer, Flush]:
        fn, vrs = self._function("set", type_), [self.variable(n).vr for n in names]
        buf: list = [_ZERO[TYPES[type_].kind]] * len(names)

        def flush() -> None:
            self._call(fn, vrs, list(buf))
        return buf, flush

    def _status_error(self, function: str, status: int) -> ComponentError | SimulationTerminated:
        """The error for a bad status; for fmi2DoStep returning Discard with fmi2Terminated true, the
        (normal) end of the simulation the FMU asked for instead."""
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        if function == "fmi2DoStep" and status == 2:
            ended = self._fmi2_terminated()
            if ended is not None:
                return ended
            label += " without asking to terminate (fmi2Terminated is false)"
        return ComponentError(f"component {self.name!r}: {function} returned {label}; FMU log: {self.log_tail()}",
                              component=self.name)

    def _terminated(self, time: float | None) -> SimulationTerminated:
        return SimulationTerminated(f"component {self.name!r} asked to end the simulation"
                                    + (f" at t = {time:.12g} s" if time is not None else ""),
                                    component=self.name, time=time)

    def _fmi2_terminated(self) -> SimulationTerminated | None:
        """After fmi2DoStep returned Discard: the FMU's request to end the run (fmi2GetBooleanStatus
        (fmi2Terminated)) with the time it reached (fmi2LastSuccessfulTime), or None if it did not ask."""
        from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

        try:
            if not self._fmu.getBooleanStatus(fmi2Terminated):
                return None
        except Exception:
            return None
        try:
            time: float | None = float(self._fmu.getRealStatus(fmi2LastSuccessfulTime))
        except Exception:
            time = None
        return self._terminated(time)

    def _has_elements(self, names: Sequence[str]) -> bool:
        return self.is_fmi3 and any("size" in self.variable(n).extra for n in names)

    def _plan(self, names: Sequence[str], what: str) -> tuple[ctypes.Array, int, list[tuple[int, int]], dict]:
        """For names that include array elements: the distinct value references, the number of values of
        one call on all of them, (name index, position in that call) pairs, and each vr's offset."""
        self._real_vrs(names, what)
        vars_ = [self.variable(n) for n in names]
        offsets, total = self._offsets(vars_)
        places = [(i, offsets[v.vr] + v.extra.get("element", 0)) for i, v in enumerate(vars_)]
        return (ctypes.c_uint * len(offsets))(*offsets), total, places, offsets

    def _array_reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        vr, total, places, _ = self._plan(names, "reading")
        nvr = len(vr)
        buf = (ctypes.c_double * len(names))()
        scratch = (ctypes.c_double * total)()
        inst, f = self.instance, self.dll.fmi3GetFloat64

        def fetch() -> None:
            st = f(inst, vr, nvr, scratch, total)
            if st > 1:
                raise self._status_error("fmi3GetFloat64", st)
            for i, p in places:
                buf[i] = scratch[p]
        return buf, fetch

    def _array_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        vr, total, places, offsets = self._plan(names, "writing")
        nvr = len(vr)
        buf = (ctypes.c_double * len(names))()
        scratch = (ctypes.c_double * total)()
        arrays = [(offsets[a], offsets[a] + len(values), values) for a, values in self._arrays.items()
                  if a in offsets]
        inst, f = self.instance, self.dll.fmi3SetFloat64

        def flush() -> None:
            for start, end, values in arrays:
                scratch[start:end] = values
            for i, p in places:
                scratch[p] = buf[i]
            st = f(inst, vr, nvr, scratch, total)
            if st > 1:
                raise self._status_error("fmi3SetFloat64", st)
            for start, end, values in arrays:
                values[:] = scratch[start:end]
        return buf, flush

    def _c_function(self, verb: str, type_: str) -> tuple[Any, str, Any]:
        """The library's get/set function for a numeric type, its name and the C type of one value."""
        info = TYPES[type_]
        fname = f"fmi3{verb}{info.call3}" if self.is_fmi3 else f"fmi2{verb}{info.call2}"
        return getattr(self.dll, fname), fname, info.c3 if self.is_fmi3 else info.c2

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        """A typed C buffer (one type per reader) refreshed by one call; String and Binary: a list."""
        if self._has_elements(names):
            return self._array_reader(names)
        type_, vr = self._typed_vrs(names, "reading")
        if not TYPES[type_].numeric:
            return self._slow_reader(type_, names)
        n = len(names)
        f, fname, ctype = self._c_function("Get", type_)
        buf = (ctype * n)()
        inst = self.instance
        if self.is_fmi3:
            def fetch() -> None:
                st = f(inst, vr, n, buf, n)
                if st > 1:
                    raise self._status_error(fname, st)
            fetch.inline = (f, (inst, vr, n, buf, n), fname)  # type: ignore[attr-defined]
        else:
            def fetch() -> None:
                st = f(inst, vr, n, buf)
                if st > 1:
                    raise self._status_error(fname, st)
            fetch.inline = (f, (inst, vr, n, buf), fname)  # type: ignore[attr-defined]
        return buf, fetch

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        """A typed C buffer (one type per writer) pushed by one call; String and Binary: a list."""
        if self._has_elements(names):
            return self._array_writer(names)
        type_, vr = self._typed_vrs(names, "writing")
        if not TYPES[type_].numeric:
            return self._slow_writer(type_, names)
        n = len(names)
        f, fname, ctype = self._c_function("Set", type_)
        buf = (ctype * n)()
        inst = self.instance
        if self.is_fmi3:
            def flush() -> None:
                st = f(inst, vr, n, buf, n)
                if st > 1:
                    raise self._status_error(fname, st)
            flush.inline = (f, (inst, vr, n, buf, n), fname)  # type: ignore[attr-defined]
        else:
            def flush() -> None:
                st = f(inst, vr, n, buf)
                if st > 1:
                    raise self._status_error(fname, st)
            flush.inline = (f, (inst, vr, n, buf), fname)  # type: ignore[attr-defined]
        return buf, flush

    def stepper(self) -> Any:
        """A fast do_step(t, h) that raises ComponentError on Discard, Error or Fatal."""
        inst = self.instance
        if self.is_fmi3:
            flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            p_event, p_term, p_early = (ctypes.pointer(x) for x in flags)
            p_last = ctypes.pointer(last)
            f, fname = self.dll.fmi3DoStep, "fmi3DoStep"

            def step(t: float, h: float) -> None:
                st = f(inst, t, h, True, p_event, p_term, p_early, p_last)
                if st > 1:
                    raise self._status_error(fname, st)
                if flags[1].value or flags[2].value:
                    self._step_flags(t, h, flags[1].value, flags[2].value, last.value)
        else:
            f, fname = self.dll.fmi2DoStep, "fmi2DoStep"

            def step(t: float, h: float) -> None:
                st = f(inst, t, h, 1)
                if st > 1:
                    raise self._status_error(fname, st)
            step.inline = (f, (inst, "t", "H", 1), fname)  # type: ignore[attr-defined]
        return step

    def _step_flags(self, t: float, h: float, terminate: bool, early: bool, last: float) -> None:
        """fmi3DoStep's terminateSimulation and earlyReturn. The FMU is instantiated with
        earlyReturnAllowed = false, so it may stop before t + h only when it ends the simulation; then, as
        FMPy does, the run ends at lastSuccessfulTime (else at t + h)."""
        if terminate:
            raise self._terminated(last if early and last < t + h else t + h)
        raise ComponentError(f"component {self.name!r}: fmi3DoStep returned early (earlyReturn = true, "
                             f"lastSuccessfulTime = {last:.12g} s) although the importer did not allow early "
                             f"return (earlyReturnAllowed = false); FMU log: {self.log_tail()}", component=self.name)

    def status_error(self, function: str, status: int) -> ComponentError | SimulationTerminated:
        return self._status_error(function, status)

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        if not self.can_interpolate_inputs or self.is_fmi3:
            raise ComponentError(f"component {self.name!r} cannot interpolate inputs "
                                 f"({'FMI 3.0 co-simulation has no input-derivative call' if self.is_fmi3 else 'canInterpolateInputs is false'})")
        vr = self._real_vrs(names, "input derivatives")
        n = len(names)
        buf = (ctypes.c_double * n)()
        order = (ctypes.c_int * n)(*([1] * n))
        inst, f = self.instance, self.dll.fmi2SetRealInputDerivatives

        def flush() -> None:
            st = f(inst, vr, n, order, buf)
            if st > 1:
                raise self._status_error("fmi2SetRealInputDerivatives", st)
        return buf, flush

    def set_input_derivatives(self, names: Sequence[str], derivatives: Sequence[float]) -> None:
        buf, flush = self.derivative_writer(names)
        buf[:] = list(derivatives)
        flush()

    # state ---------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        if not self.can_get_set_state:
            return super().get_state()
        return self._call("getFMUState" if self.is_fmi3 else "getFMUstate")

    def set_state(self, state: Any) -> None:
        if not self.can_get_set_state:
            super().set_state(state)
        self._call("setFMUState" if self.is_fmi3 else "setFMUstate", state)

    def reset(self) -> None:
        """Return to the state after instantiation (fmi2Reset / fmi3Reset): start values from the model
        description; values set before instantiation and not yet applied are dropped too."""
        self._call("reset")
        self._pending = {}
        if self._sizes:   # the FMU's structural parameters are back at their start values
            self._sizes = {}
            self._variables = _variables(self.model_description, self.is_fmi3)
            self._arrays = {}
        self._reset_arrays()
