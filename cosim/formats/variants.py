"""Compiled and plain variants of Python components, chosen by a scenario without naming the classes.

A Python class that has a compiled twin names it (`Component.compiled_variant`, "package.module:Class"), the twin
names its plain class (`Component.plain_variant`). A scenario asks for one with ``[experiment]
compiled_components = true | false`` (every component that offers the variant) or a component's own ``compiled =
true | false`` (which wins); a caller (the report, a test, `load(..., compiled=)`) can force one for every
component. A component without the variant asked for keeps its class, unless its own key asked: then it is an
error naming the class. The choice is made when the scenario is loaded, so `ComponentSpec.cls` is the class that
runs (run ids, fingerprints and exports see it).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from cosim.core.errors import ConfigError
from cosim.core.loading import load_object

if TYPE_CHECKING:
    from cosim.formats.scenario import ComponentSpec


def twin(cls: type, compiled: bool) -> str | None:
    """The class ("module:Class") of the variant asked for: `cls`'s own declaration (never a parent's); None when
    `cls` is that variant already or has none."""
    return vars(cls).get("compiled_variant" if compiled else "plain_variant")


def is_compiled(cls: type) -> bool:
    """Whether `cls` is the compiled variant of a plain class."""
    return vars(cls).get("plain_variant") is not None


def choose_variants(components: Mapping[str, ComponentSpec], default: bool | None = None,
                    force: bool | None = None) -> None:
    """Set each Python component's class to the variant asked for: `force` (the caller's), else its own
    `compiled` key, else `default` ([experiment] compiled_components); None everywhere keeps the class given."""
    for spec in components.values():
        want = force if force is not None else spec.compiled if spec.compiled is not None else default
        if spec.cls is None or want is None:
            continue
        cls = load_object(spec.cls, spec.base_dir, spec.where)
        target = twin(cls, want) if isinstance(cls, type) else None
        if target is not None:
            spec.cls = target
        elif want and spec.compiled and force is None and not (isinstance(cls, type) and is_compiled(cls)):
            raise ConfigError(f"{spec.where}: compiled = true, but class {spec.cls!r} has no compiled variant "
                              "(its class declares none in compiled_variant); remove the key or give a class "
                              "that has one")


def describe(spec: ComponentSpec, component: object) -> str:
    """How a built component runs, for `cosim run`'s summary: FMU, data, compiled or Python (and whether a
    compiled variant was left out)."""
    if spec.fmu is not None:
        return "FMU"
    if spec.source is not None:
        return "data"
    cls = type(component)
    if is_compiled(cls):
        return "compiled"
    return "Python (compiled variant available)" if twin(cls, True) else "Python"
