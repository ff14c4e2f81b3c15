"""FMU resolvers: `prefix:name` FMU references (such as `builtin:hydraulic_servo`) turned into paths.

Resolvers register under a prefix, directly or through the entry-point group `cosim.fmu_resolvers`
(loaded once, on the first lookup). Step 0 stub: the final signatures; engineer B fills in the bodies.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

Resolver = Callable[[str, str], Path]   # (name, fmi_version) -> path of the FMU
ENTRY_POINT_GROUP = "cosim.fmu_resolvers"

_RESOLVERS: dict[str, Resolver] = {}


def register_resolver(prefix: str, func: Resolver) -> None:
    """Resolve FMU references `prefix:name` with func(name, fmi_version)."""
    _RESOLVERS[prefix] = func


def resolve_fmu(target: str | Path, fmi_version: str, base_dir: Path) -> Path:
    """The path of the FMU `target` names: `prefix:name` through its resolver, else a path relative to base_dir."""
    raise NotImplementedError("cosim.fmi.resolvers.resolve_fmu: filled in by the fmi/formats part")
