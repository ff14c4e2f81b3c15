"""PythonComponent: the base class of components written in Python."""
from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

from cosim.core.codegen import compile_function
from cosim.core.component import Buffer, Capabilities, Component, Fetch, Flush
from cosim.core.variables import TYPES, Variable, convert, type_name


class PythonComponent(Component):
    """Base class for components written in Python.

    Subclasses declare their variables in ``__init__`` (as PythonFMU slaves do) and implement
    ``do_step``. Each declared variable is a plain attribute of the instance, so ``do_step`` reads
    inputs and writes outputs as ``self.u``, ``self.y``; parameters are attributes too. Override
    ``exit_initialization`` to compute derived constants and the initial outputs.

    State save/restore deep-copies the instance dictionary, so any internal state held in
    attributes (floats, numpy arrays) is covered without extra code.
    """

    capabilities = Capabilities(can_get_set_state=True)
    _reset_point: Any = None       # get_state() right after instantiate: what reset() restores

    def __init__(self, name: str) -> None:
        self.name = name
        self._variables: dict[str, Variable] = {}

    @property
    def variables(self) -> dict[str, Variable]:
        return self._variables

    def declare(self, name: str, causality: str, start: Any = 0.0, *, unit: str = "",
                description: str = "", variability: str | None = None, type: str | None = None,
                min: float | None = None, max: float | None = None) -> None:
        """Declare a variable and create its attribute with the start value."""
        if not name.isidentifier():
            raise ValueError(f"{self.__class__.__name__}: variable name {name!r} must be a Python identifier")
        if name in self._variables:
            raise ValueError(f"{self.__class__.__name__}: variable {name!r} declared twice")
        if type is None:
            type = {bool: "Boolean", int: "Int32", str: "String", bytes: "Binary"}.get(start.__class__,
                                                                                    "Float64")
        if variability is None:
            variability = "tunable" if causality == "parameter" else (
                "continuous" if TYPES[type_name(type)].kind == "float" else "discrete")
        self._variables[name] = Variable(name=name, vr=len(self._variables), type=type, causality=causality,
                                         variability=variability, unit=unit, start=start,
                                         description=description, min=min, max=max)
        setattr(self, name, start)

    def get(self, names: Sequence[str]) -> list:
        return [getattr(self, self.variable(n).name) for n in names]

    def set(self, values: Mapping[str, Any]) -> None:
        for n, v in values.items():
            setattr(self, n, convert(v, self.variable(n), bounds=False))

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        for n in names:
            self.variable(n)
        buf = [0.0] * len(names)
        return buf, compile_function("fetch", [], [f"b[{i}] = c.{n}" for i, n in enumerate(names)], {"b": buf, "c": self})

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        for n in names:
            self.variable(n)
        buf = [0.0] * len(names)
        return buf, compile_function("flush", [], [f"c.{n} = b[{i}]" for i, n in enumerate(names)], {"b": buf, "c": self})

    def instantiate(self) -> None:
        """Keep the state after construction and parameters as the point reset() returns to."""
        try:
            self._reset_point = self.get_state()
        except Exception:       # state that does not copy: a sweep builds the component afresh for every run
            self._reset_point = None

    def free(self) -> None:
        """Give the reset point back (a subclass's get_state may hand out states it counts or owns)."""
        point, self._reset_point = self._reset_point, None
        if point is not None:
            self.free_state(point)

    @property
    def can_reset(self) -> bool:
        return self._reset_point is not None

    def reset(self) -> None:
        if not self.can_reset:
            super().reset()
        self.set_state(self._reset_point)

    def get_state(self) -> Any:
        return copy.deepcopy({k: v for k, v in self.__dict__.items() if k not in ("_variables", "_reset_point")})

    def set_state(self, state: Any) -> None:
        self.__dict__.update(copy.deepcopy(state))
