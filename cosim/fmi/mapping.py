"""Variable renaming: a component seen under the names a scenario uses, whatever its own names are.

``map = { F_L = "cylinder.force" }`` in a component table says that the scenario's ``F_L`` is the
FMU's ``cylinder.force``. `RenamedComponent` wraps the component so that connections, parameters,
output patterns and events only ever see scenario-side names; unmapped variables keep their own
names. A map entry may also state the unit the scenario expects, ``F_L = { name = "cylinder.force",
unit = "N" }``, checked against the FMU's declared unit when the scenario is loaded.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cosim.core.component import Buffer, Capabilities, Component, Fetch, Flush
from cosim.core.errors import ConfigError, CosimError, did_you_mean
from cosim.core.tomlfile import flatten_dotted
from cosim.core.variables import Variable
from cosim.fmi.event_mode import WithoutEventMode

if TYPE_CHECKING:
    from cosim.core.native import NativeStep


def parse_map(table: Any, where: str) -> dict[str, tuple[str, str | None]]:
    """{scenario_name: "fmu_name" | {name, unit}} -> {scenario_name: (fmu_name, unit or None)}."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: map must be a table {{ scenario_name = \"fmu_name\" }}")
    out: dict[str, tuple[str, str | None]] = {}
    for key, value in flatten_dotted(table, leaf=_is_target).items():
        if isinstance(value, str):
            out[key] = (value, None)
        elif isinstance(value, dict) and isinstance(value.get("name"), str) and set(value) <= {"name", "unit"}:
            unit = value.get("unit")
            if unit is not None and not isinstance(unit, str):
                raise ConfigError(f"{where}: map.{key}: unit must be a string")
            out[key] = (value["name"], unit)
        else:
            raise ConfigError(f"{where}: map.{key} must be \"fmu_name\" or {{ name = \"fmu_name\", unit = \"N\" }}, "
                              f"not {value!r}")
    return out


def _is_target(value: dict) -> bool:
    """{name, unit}: one map target, not a level of dotted scenario names written unquoted."""
    return isinstance(value.get("name"), str) and set(value) <= {"name", "unit"}


class RenamedComponent(WithoutEventMode, Component):
    """`inner` with its variables renamed by `mapping` (scenario name -> inner name).

    Readers, writers and the stepper are the inner component's own, so the fast path is unchanged. Every
    method and attribute of Component is forwarded here explicitly (a default of Component's would hide the
    inner one's: __getattr__ never fires for a name Component defines; tests/fmi/test_wrapper_contract.py
    checks it), except those computed from `variables` (variable, inputs, outputs) and `capabilities`.
    Any other attribute (is_fmi3, reset, ...) is the inner component's, through __getattr__.
    """

    @property
    def interface(self) -> str:
        return self.inner.interface

    def __init__(self, inner: Component, mapping: Mapping[str, str | tuple[str, str | None]], where: str = "") -> None:
        self.inner = inner
        self.name = inner.name
        self._mapping, self._where = mapping, where or f"component {inner.name!r}"
        self._rename()

    def _rename(self) -> None:
        """Build the scenario-side variables from the inner component's (again when those change: an FMI 3.0
        structural parameter resizes arrays)."""
        inner, mapping, where = self.inner, self._mapping, self._where
        self._source = inner.variables
        self.to_inner: dict[str, str] = {}
        units: dict[str, str | None] = {}
        for outer, target in mapping.items():
            fmu_name, unit = (target, None) if isinstance(target, str) else target
            if fmu_name not in inner.variables:
                raise ConfigError(f"{where}: map: {outer} = {fmu_name!r}: the component has no variable {fmu_name!r}"
                                  f"{did_you_mean(fmu_name, inner.variables)}")
            if fmu_name in self.to_inner.values():
                raise ConfigError(f"{where}: map: {fmu_name!r} is mapped twice")
            self.to_inner[outer] = fmu_name
            units[outer] = unit
        renamed = set(self.to_inner.values())
        self._variables: dict[str, Variable] = {}
        reverse = {v: k for k, v in self.to_inner.items()}
        for name, var in inner.variables.items():
            outer = reverse.get(name, name)
            if outer != name and outer in inner.variables and outer not in renamed:
                raise ConfigError(f"{where}: map: {outer} = {name!r} hides the component's own variable {outer!r}; "
                                  "map that one too")
            expected = units.get(outer)
            if expected is not None and var.unit and var.unit != expected:
                raise ConfigError(f"{where}: map: unit mismatch: {outer} = {name!r} is in {var.unit!r} in the FMU, "
                                  f"the scenario expects {expected!r}")
            self._variables[outer] = dataclasses.replace(var, name=outer, extra={**var.extra, "inner_name": name})
            self.to_inner.setdefault(outer, name)

    @property
    def variables(self) -> dict[str, Variable]:
        return self._variables

    def __getattr__(self, attr: str) -> Any:
        if attr == "inner":
            raise AttributeError(attr)
        return getattr(self.inner, attr)

    @property
    def capabilities(self) -> Capabilities:  # type: ignore[override]
        return self.inner.capabilities

    @property
    def model_description(self) -> Any:  # type: ignore[override]
        return self.inner.model_description

    def inner_names(self) -> Mapping[str, str]:
        """Scenario name -> the inner component's own name, for every variable."""
        return self.to_inner

    def input_files(self) -> list:
        return self.inner.input_files()

    @property
    def integration_note(self) -> str | None:
        return self.inner.integration_note

    def limit_tolerance(self, tolerance: float) -> bool:
        return self.inner.limit_tolerance(tolerance)

    def _names(self, names: Sequence[str]) -> list[str]:
        return [self.to_inner[self.variable(n).name] for n in names]

    def record_events(self, names: Sequence[str] | None) -> None:
        self.inner.record_events(None if names is None else self._names(names))

    def take_event_rows(self) -> list[list]:
        return self.inner.take_event_rows()

    def instantiate(self) -> None:
        self.inner.instantiate()

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self.inner.setup(start_time, stop_time)

    def enter_initialization(self) -> None:
        self.inner.enter_initialization()

    def exit_initialization(self) -> None:
        self.inner.exit_initialization()

    def do_step(self, t: float, h: float) -> None:
        self.inner.do_step(t, h)

    def stepper(self) -> Any:
        return self.inner.stepper()

    def terminate(self) -> None:
        self.inner.terminate()

    def free(self) -> None:
        self.inner.free()

    def get(self, names: Sequence[str]) -> list:
        return self.inner.get(self._names(names))

    def set(self, values: Mapping[str, Any]) -> None:
        self.inner.set({self.to_inner[self.variable(n).name]: v for n, v in values.items()})
        if self.inner.variables is not self._source:
            self._rename()

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        return self.inner.reader(self._names(names))

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        return self.inner.writer(self._names(names))

    def set_input_derivatives(self, names: Sequence[str], derivatives: Sequence[float]) -> None:
        self.inner.set_input_derivatives(self._names(names), derivatives)

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        return self.inner.derivative_writer(self._names(names))

    @property
    def can_reset(self) -> bool:
        return self.inner.can_reset

    def reset(self) -> None:
        self.inner.reset()
        if self.inner.variables is not self._source:     # structural parameters back at their start values
            self._rename()

    def get_state(self) -> Any:
        return self.inner.get_state()

    def set_state(self, state: Any) -> None:
        self.inner.set_state(state)

    def free_state(self, state: Any) -> None:
        self.inner.free_state(state)

    def native_step(self) -> NativeStep | None:
        """The inner component's native step, its input and output names the scenario's."""
        ns = self.inner.native_step()
        if ns is None:
            return None
        outer = {inner: name for name, inner in self.to_inner.items()}
        return dataclasses.replace(ns, input_names=tuple(outer[n] for n in ns.input_names),
                                   output_names=tuple(outer[n] for n in ns.output_names))

    def status_error(self, function: str, status: int) -> CosimError:
        return self.inner.status_error(function, status)

    def warnings_note(self) -> str | None:
        return self.inner.warnings_note()

    def log_tail(self) -> str:
        return self.inner.log_tail()
