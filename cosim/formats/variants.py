"""Compiled and plain variants of Python components, chosen by a scenario without naming the classes.

A Python class that has a compiled twin names it (`Component.compiled_variant`, "package.module:Class"), the twin
names its plain class (`Component.plain_variant`); only two classes that name each other are twins. A scenario
asks for one with ``[experiment] compiled_components = true | false`` (every component that offers the variant)
or a component's own ``compiled = true | false`` (which wins); a caller (the report, a test, `load(...,
compiled=)`) can force one for every component. A component without the variant asked for keeps its class,
unless its own key asked: then it is an error naming the class. The choice is made when the scenario is loaded, so
`ComponentSpec.cls` is the class that runs (run ids, fingerprints and exports see it).
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.core.component import Component
from cosim.core.errors import ConfigError
from cosim.core.loading import load_object

if TYPE_CHECKING:
    from cosim.formats.scenario import ComponentSpec


def _name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def twin(cls: type, compiled: bool, base_dir: Path, where: str) -> str | None:
    """The class ("module:Class") of the variant asked for, when the two classes name each other: a subclass of
    either inherits its parent's declaration, which names another class than itself, so it has no twin. None when
    `cls` is that variant already or has none."""
    target = cls.compiled_variant if compiled else cls.plain_variant
    if target is None:
        return None
    other = load_object(target, base_dir, where)
    back = (other.plain_variant if compiled else other.compiled_variant) if _is_component(other) else None
    return target if back == _name(cls) else None


def _is_component(obj: Any) -> bool:
    return isinstance(obj, type) and issubclass(obj, Component)


def compiled_key(value: Any, python_class: bool, where: str) -> bool | None:
    """A `compiled` (or [experiment] `compiled_components`) value, checked: true, false or not given. `where`
    names the file and the key."""
    if value is None:
        return None
    if not isinstance(value, bool):
        raise ConfigError(f"{where} must be true or false, not {value!r}")
    if not python_class:
        raise ConfigError(f"{where} chooses the variant of a Python component ('class'); an FMU or a data source "
                          "has none")
    return value


def choose_variants(components: Mapping[str, ComponentSpec], default: bool | None = None,
                    force: bool | None = None) -> None:
    """Set each Python component's class to the variant asked for: `force` (the caller's), else its own
    `compiled` key, else `default` ([experiment] compiled_components); None everywhere keeps the class given."""
    for spec in components.values():
        want = force if force is not None else spec.compiled if spec.compiled is not None else default
        if spec.cls is None or want is None:
            continue
        cls = load_object(spec.cls, spec.base_dir, spec.where)
        target = twin(cls, want, spec.base_dir, spec.where) if _is_component(cls) else None
        if target is not None:
            spec.cls = target
        elif want and spec.compiled and force is None and not (_is_component(cls) and cls.plain_variant):
            raise ConfigError(f"{spec.where}: compiled = true, but class {spec.cls!r} has no compiled variant "
                              "(no compiled_variant naming it back); remove the key or give a class that has one")


def describe(spec: ComponentSpec, component: object) -> str:
    """How a built component runs, for `cosim run`'s summary: FMU, data, compiled or Python (and whether a
    compiled variant was left out)."""
    if spec.fmu is not None:
        return "FMU"
    if spec.source is not None:
        return "data"
    cls = type(component)
    if cls.plain_variant is not None:
        return "compiled"
    return "Python (compiled variant available)" if cls.compiled_variant is not None else "Python"
