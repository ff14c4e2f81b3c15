"""Variable declarations shared by FMU and Python components, named as in the FMI standard.

`TYPES` is the one table of variable types: the FMI 3.0 names as they are, each with its kind, value
range, the fmpy/FMI function suffixes for FMI 2.0 and 3.0, the C types of those calls and a numpy
dtype. Every question "what kind of value is this?" is answered here.
"""
from __future__ import annotations

import ctypes
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

from cosim.core.errors import ConfigError

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local", "independent",
               "structuralParameter")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")


@dataclass(frozen=True, slots=True)
class TypeInfo:
    """One FMI variable type.

    kind: "float", "integer", "boolean", "string", "binary", "enumeration" or "clock".
    fmi2: the FMI 2.0 type it is (None: not in FMI 2.0). call2/call3: the suffix of the get/set
    functions (fmi2GetInteger for an FMI 2.0 Enumeration, fmi3GetInt64 for an FMI 3.0 one, as FMPy
    does). c2/c3: the C type of one value in those calls (None: not a plain C number).
    """

    name: str
    kind: str
    lo: float | int | None
    hi: float | int | None
    fmi2: str | None
    call2: str | None
    call3: str
    c2: Any
    c3: Any
    dtype: str

    @property
    def numeric(self) -> bool:
        """Whether values fit a typed C buffer (the master's fast path)."""
        return self.kind in ("float", "integer", "boolean", "enumeration")

    def range_text(self) -> str:
        if self.kind == "boolean":
            return "true or false"
        if self.lo is None:
            return "any text" if self.kind == "string" else "bytes" if self.kind == "binary" else ""
        if self.kind == "float":
            return "a finite number" + (f" in [{self.lo:.7g}, {self.hi:.7g}]" if self.name == "Float32" else "")
        return f"a whole number in [{self.lo}, {self.hi}]"


def _int(name: str, bits: int, signed: bool, fmi2: str | None = None, call2: str | None = None) -> TypeInfo:
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    c = getattr(ctypes, f"c_{'' if signed else 'u'}int{bits}")
    return TypeInfo(name, "integer", lo, hi, fmi2, call2, name, c if call2 else None, c,
                    f"{'' if signed else 'u'}int{bits}")


_F32 = float.fromhex("0x1.fffffep+127")
_F64 = float.fromhex("0x1.fffffffffffffp+1023")
TYPES: dict[str, TypeInfo] = {t.name: t for t in (
    TypeInfo("Float32", "float", -_F32, _F32, None, None, "Float32", None, ctypes.c_float, "float32"),
    TypeInfo("Float64", "float", -_F64, _F64, "Real", "Real", "Float64", ctypes.c_double, ctypes.c_double,
             "float64"),
    _int("Int8", 8, True), _int("UInt8", 8, False), _int("Int16", 16, True), _int("UInt16", 16, False),
    _int("Int32", 32, True, "Integer", "Integer"), _int("UInt32", 32, False), _int("Int64", 64, True),
    _int("UInt64", 64, False),
    TypeInfo("Boolean", "boolean", None, None, "Boolean", "Boolean", "Boolean", ctypes.c_int, ctypes.c_bool, "bool"),
    TypeInfo("String", "string", None, None, "String", "String", "String", None, None, "object"),
    TypeInfo("Binary", "binary", None, None, None, None, "Binary", None, None, "object"),
    TypeInfo("Enumeration", "enumeration", -(1 << 63), (1 << 63) - 1, "Enumeration", "Integer", "Int64",
             ctypes.c_int, ctypes.c_int64, "int64"),
    TypeInfo("Clock", "clock", None, None, None, None, "Clock", None, ctypes.c_bool, "bool"),
)}
FMI2_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Enumeration"}


def type_name(name: str) -> str:
    """The table's name for an FMI 3.0 or FMI 2.0 type name ("Real" -> "Float64", "Integer" -> "Int32")."""
    if name in TYPES:
        return name
    if name in FMI2_TYPES:
        return FMI2_TYPES[name]
    raise ValueError(f"type {name!r} is not an FMI type ({', '.join(TYPES)}; FMI 2.0: {', '.join(FMI2_TYPES)})")


@dataclass(slots=True)
class Variable:
    """One scalar variable of a component, with the attributes of an FMI ScalarVariable.

    `type` is the FMI 3.0 type name (FMI 2.0 names are accepted and mapped: Real -> Float64,
    Integer -> Int32). `items` lists an Enumeration's (name, value) pairs.
    """

    name: str
    vr: int
    type: str = "Float64"
    causality: str = "local"
    variability: str = "continuous"
    unit: str = ""
    start: Any = None
    description: str = ""
    min: float | None = None
    max: float | None = None
    extra: dict = field(default_factory=dict)
    items: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        if self.causality not in CAUSALITIES:
            raise ValueError(f"variable {self.name!r}: causality {self.causality!r} is not one of {CAUSALITIES}")
        if self.variability not in VARIABILITIES:
            raise ValueError(f"variable {self.name!r}: variability {self.variability!r} is not one of {VARIABILITIES}")
        try:
            self.type = type_name(self.type)
        except ValueError as exc:
            raise ValueError(f"variable {self.name!r}: {exc}") from None

    @property
    def info(self) -> TypeInfo:
        return TYPES[self.type]

    @property
    def kind(self) -> str:
        return TYPES[self.type].kind

    @property
    def fmi2_type(self) -> str | None:
        """The FMI 2.0 name of this type (Real, Integer, Boolean, String, Enumeration), None if it has none."""
        return TYPES[self.type].fmi2

    @property
    def settable_before_init(self) -> bool:
        return self.causality in ("parameter", "input", "structuralParameter") or (
            self.causality == "local" and self.variability != "constant" and self.start is not None)

    @property
    def tunable(self) -> bool:
        """Whether the value may change between steps (inputs and tunable parameters)."""
        return self.causality == "input" or (self.causality == "parameter" and self.variability == "tunable")

    def settable(self, phase: str) -> bool:
        """Whether the value may be set in `phase`: "instantiated" or "initialization" (parameters, inputs, start
        values) or "running" (between steps: inputs and tunable parameters)."""
        if phase in ("instantiated", "initialization"):
            return self.settable_before_init
        if phase == "running":
            return self.tunable
        raise ValueError(f"unknown phase {phase!r}")

    def range_text(self, bounds: bool = True) -> str:
        """The values this variable accepts, for error messages (bounds: with its declared min/max)."""
        if self.kind == "enumeration" and self.items:
            return "one of " + ", ".join(f"{n} ({v})" for n, v in self.items)
        declared = bounds and (self.min is not None or self.max is not None)
        lo = self.min if declared and self.min is not None else self.info.lo
        hi = self.max if declared and self.max is not None else self.info.hi
        if self.kind == "integer":
            return f"a whole number in [{lo}, {hi}]"
        if self.kind == "float" and declared:
            return f"a finite number in [{lo:.7g}, {hi:.7g}]"
        return self.info.range_text()


class BadValue(ConfigError):
    """A value that does not fit a variable; the message names the variable, its type and what it accepts."""


def convert(value: Any, var: Variable, text: bool = False, bounds: bool = True) -> Any:
    """`value` as `var`'s type, strictly: no truthiness, no wrapping, no rounding, no nan or inf.

    text=True: `value` came from a command line (a string may spell a Boolean as true/false/1/0, a
    number, an Enumeration item). bounds=False: the type's range only, not the declared min/max
    (the FMU itself judges those). Raises BadValue naming the variable, its type and what it accepts.
    """
    given = value
    if isinstance(value, numbers.Integral) and not isinstance(value, (int, bool)):
        value = bool(value) if type(value).__name__ == "bool_" else int(value)    # numpy scalars
    elif type(value).__name__ == "bool_":
        value = bool(value)
    elif isinstance(value, numbers.Real) and not isinstance(value, (int, float)):
        value = float(value)
    return _CONVERTERS[var.kind](value, _Check(var, given, text, bounds))


@dataclass(frozen=True, slots=True)
class _Check:
    """What a converter needs besides the value: the variable, the value as given, and the options."""

    var: Variable
    given: Any
    text: bool
    bounds: bool

    def bad(self) -> BadValue:
        return BadValue(f"{self.var.name} is {self.var.type}; {self.given!r} is not {self.var.range_text(self.bounds)}")

    def number(self, value: Any) -> int | float:
        """A number (from text on a command line), not a bool."""
        if isinstance(value, str) and self.text:
            try:
                value = float(value) if self.var.kind == "float" else int(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.bad()
        return value

    def whole(self, value: Any) -> int:
        value = self.number(value)
        if isinstance(value, float):
            if not math.isfinite(value) or not value.is_integer():
                raise self.bad()
            value = int(value)
        return value


def _to_bool(value: Any, c: _Check) -> bool:
    if isinstance(value, bool):
        return value
    if c.text and isinstance(value, (str, int)) and str(value).strip().lower() in ("true", "false", "1", "0"):
        return str(value).strip().lower() in ("true", "1")
    raise BadValue(f"{c.var.name} is {c.var.type}; {c.given!r} is not true or false"
                   + (" (on the command line also 1 or 0)" if c.text else ""))


def _to_str(value: Any, c: _Check) -> str:
    if isinstance(value, str):
        return value
    raise c.bad()


def _to_binary(value: Any, c: _Check) -> bytes:
    if isinstance(value, (bytes, bytearray)):
        return bytes(value)
    if isinstance(value, str):
        try:
            return bytes.fromhex(value.removeprefix("0x"))
        except ValueError:
            pass
    raise BadValue(f"{c.var.name} is Binary; {c.given!r} is not bytes or a hex string such as '0a1b'")


def _to_float(value: Any, c: _Check) -> float:
    x = float(c.number(value))
    var = c.var
    if not math.isfinite(x) or not (var.info.lo <= x <= var.info.hi):
        raise c.bad()
    if c.bounds and ((var.min is not None and x < var.min) or (var.max is not None and x > var.max)):
        raise c.bad()
    return x


def _to_int(value: Any, c: _Check) -> int:
    value = c.whole(value)
    var = c.var
    lo = var.min if c.bounds and var.min is not None else var.info.lo
    hi = var.max if c.bounds and var.max is not None else var.info.hi
    if not lo <= value <= hi:
        raise c.bad()
    return value


def _to_enum(value: Any, c: _Check) -> int:
    items = c.var.items
    if not items:
        return _to_int(value, c)
    if isinstance(value, str):
        for name, number in items:
            if name == value:
                return number
    value = c.whole(value)
    if value not in {v for _, v in items}:
        raise c.bad()
    return value


_CONVERTERS = {"boolean": _to_bool, "clock": _to_bool, "string": _to_str, "binary": _to_binary,
               "float": _to_float, "integer": _to_int, "enumeration": _to_enum}
