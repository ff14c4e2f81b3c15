"""FMU resolvers: `prefix:name` FMU references (such as `builtin:hydraulic_servo`) turned into paths.

The engine knows no FMU by name. An application registers a resolver for a prefix, either in code
(`register_resolver`) or as an entry point of the group `cosim.fmu_resolvers` in its package metadata
(the `builtin:` FMUs of this repository: `fmus.plugin:resolve_builtin`); the group is loaded once, on
the first lookup of a prefix that is not registered yet.
"""
from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from cosim.core.errors import ConfigError

Resolver = Callable[[str, str], Path]   # (name, fmi_version) -> path of the FMU
ENTRY_POINT_GROUP = "cosim.fmu_resolvers"

_RESOLVERS: dict[str, Resolver] = {}
_LOADED: list[bool] = []                 # the entry points were read (once per process)
_PREFIX = re.compile(r"([A-Za-z][A-Za-z0-9_+.-]*):(?![/\\])")   # "builtin:x", not "C:\x" or "file:/x"


def register_resolver(prefix: str, func: Resolver) -> None:
    """Resolve FMU references `prefix:name` with func(name, fmi_version)."""
    _RESOLVERS[prefix] = func


def _load_entry_points() -> None:
    if _LOADED:
        return
    _LOADED.append(True)
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _RESOLVERS:
            try:
                _RESOLVERS[ep.name] = ep.load()
            except Exception as exc:   # a broken plug-in must not hide the others; its prefix reports it
                _RESOLVERS[ep.name] = _broken(ep.name, ep.value, exc)


def _broken(prefix: str, value: str, exc: Exception) -> Resolver:
    def resolve(name: str, fmi_version: str) -> Path:
        raise ConfigError(f"FMU {prefix}:{name}: the resolver {value!r} cannot be loaded "
                          f"({type(exc).__name__}: {exc})")
    return resolve


def prefixes() -> list[str]:
    """The registered prefixes, entry points included."""
    _load_entry_points()
    return sorted(_RESOLVERS)


def is_reference(target: str | Path) -> bool:
    """Whether `target` reads `prefix:name` (builtin:shank), not a path (C:\\x is a Windows drive)."""
    match = _PREFIX.match(str(target))
    return match is not None and len(match.group(1)) > 1


def resolve_fmu(target: str | Path, fmi_version: str, base_dir: Path) -> Path:
    """The path of the FMU `target` names: `prefix:name` through its resolver, else a path relative to base_dir."""
    text = str(target)
    if not is_reference(text):
        path = Path(text)
        return path if path.is_absolute() else Path(base_dir) / path
    match = _PREFIX.match(text)
    prefix, name = match.group(1), text[match.end():]
    if prefix not in _RESOLVERS:
        _load_entry_points()
    resolver = _RESOLVERS.get(prefix)
    if resolver is None:
        known = sorted(_RESOLVERS)
        raise ConfigError(f"FMU {text!r}: no resolver for the prefix {prefix!r}; "
                          + (f"registered: {', '.join(known)}" if known else
                             "none is registered (reinstall with pip install -e .)"))
    return Path(resolver(name, fmi_version))
