"""Run fingerprints: a hash of everything the runs of a scenario depend on besides their parameters (the resolved
scenario, its FMU files, the sources of its Python components, the package version). A finished run whose
fingerprint no longer matches is stale and runs again."""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from pathlib import Path
from typing import Any

def _resolved(scenario: Any) -> str:
    """The scenario after merging component configs and overrides, as canonical text."""
    def plain(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
        return str(obj)      # paths

    data = {"experiment": scenario.experiment, "output": scenario.output, "order": scenario.order,
            "components": scenario.components, "connections": scenario.connections, "events": scenario.events}
    return json.dumps(data, sort_keys=True, default=plain)


_DIGESTS: dict[tuple, str] = {}


def _file_digest(path: Path) -> str:
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    found = _DIGESTS.get(key)
    if found is None:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        found = _DIGESTS[key] = h.hexdigest()
    return found


def _source_files(spec: Any, comp: Any) -> list[Path]:
    """The files a component is made of: its FMU, or the module of its Python class and of the class's bases."""
    import importlib.util
    import inspect

    if spec.fmu is not None:
        path = getattr(comp, "path", None)     # the file the built component loaded (resolving builtins costs more)
        return [Path(path) if path is not None else Path(spec.resolve_fmu())]
    files: list[Path] = []
    module = str(spec.cls).partition(":")[0]
    if module.endswith(".py"):
        files.append(Path(module) if Path(module).is_absolute() else spec.base_dir / module)
    else:
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is not None and found.origin and Path(found.origin).is_file():
            files.append(Path(found.origin))
    for cls in type(comp).__mro__[1:]:
        try:
            files.append(Path(inspect.getfile(cls)))
        except (TypeError, OSError):
            pass           # built-in classes (object) have no source file
    return files


@functools.cache
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("exo-cosim")
    except PackageNotFoundError:
        return "unknown"


def _fingerprint(scenario: Any, resolved: str, system: Any) -> str:
    """A hash of everything the runs of a scenario depend on besides their parameters: the resolved scenario
    (component configs merged), every FMU file, the source of every Python component class, the package version."""
    h = hashlib.sha256(f"exo-cosim {_version()}\0{resolved}".encode())
    for name, spec in scenario.components.items():
        for file in _source_files(spec, system.component(name)):
            h.update(f"\0{name}\0{file.name}\0{_file_digest(file) if file.is_file() else 'missing'}".encode())
    return h.hexdigest()
