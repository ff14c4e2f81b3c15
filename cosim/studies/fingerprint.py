"""Run fingerprints: a hash of everything the runs of a scenario depend on besides their parameters (the resolved
scenario, every file a component is read from or declares it reads, the source of every module of the project a
Python component imports, the package version). A finished run whose fingerprint no longer matches is stale and
runs again.

Nothing in a fingerprint is an absolute path: paths in the scenario are relative to the sweep file's folder (or the
scenario's), files are named by file name and hashed by content, so a sweep folder moved as a whole resumes.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib.util
import json
import os
import sys
import sysconfig
from pathlib import Path
from typing import Any


def resolved_text(scenario: Any, base: Path | None = None) -> str:
    """The scenario after merging component configs and overrides, as canonical text; paths relative to `base`
    (default: the scenario's folder) or, inside an extracted SSP package, to the package, and no 'where' (the
    file names messages quote)."""
    from cosim.fmi.archive import extraction_folder

    folder = Path(base if base is not None else scenario.path.parent).resolve()

    def plain(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.name != "where"}
        if isinstance(obj, Path):
            path = obj.resolve()
            extracted = extraction_folder(path)
            try:
                return Path(os.path.relpath(path, extracted.resolve() if extracted else folder)).as_posix()
            except ValueError:       # another drive (Windows)
                return obj.as_posix()
        return str(obj)

    connections = [{k: v for k, v in c.items() if k != "where"} for c in scenario.connections]
    data = {"experiment": scenario.experiment, "output": scenario.output, "order": scenario.order,
            "components": scenario.components, "connections": connections, "events": scenario.events}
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
    """The files a component is made of and reads: its configs, its FMU or data file, or the module of its Python
    class and of the class's bases, the files the component declares (`input_files()`), and the project modules
    those modules import."""
    import inspect

    files: list[Path] = list(spec.configs)
    declared = [Path(f) if Path(f).is_absolute() else spec.base_dir / f for f in comp.input_files()]
    if spec.fmu is not None:   # the file the built component loaded (resolving builtins costs more)
        return files + (declared or [Path(spec.resolve_fmu())])
    if spec.source is not None:
        files.append(spec.resolve_source())
    modules = [p for p, _ in _class_module(spec)]
    for cls in type(comp).__mro__[1:]:
        try:
            modules.append(Path(inspect.getfile(cls)))
        except (TypeError, OSError):
            pass           # built-in classes (object) have no source file
    return files + declared + modules + [p for _, p in project_modules(_class_module(spec))]


def _class_module(spec: Any) -> list[tuple[Path, str | None]]:
    """(file, package) of the module a Python component's class is in; [] for other components."""
    module = str(spec.cls or "").partition(":")[0]
    if not module:
        return []
    if module.endswith(".py"):
        return [(Path(module) if Path(module).is_absolute() else spec.base_dir / module, None)]
    try:
        found = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return []
    if found is None or not found.origin or not Path(found.origin).is_file():
        return []
    return [(Path(found.origin), found.parent)]


@functools.cache
def _outside_project() -> tuple[Path, ...]:
    """Folders whose modules are not the project's: the standard library and installed packages."""
    paths = sysconfig.get_paths()
    return tuple({Path(paths[k]).resolve() for k in ("stdlib", "platstdlib", "purelib", "platlib") if k in paths})


def _in_project(path: Path) -> bool:
    resolved = path.resolve()
    return (path.suffix == ".py" and not {"site-packages", "dist-packages"} & set(resolved.parts)
            and not any(resolved.is_relative_to(p) for p in _outside_project()))


_IMPORTS: dict[tuple, list[tuple[str, Path, str | None]]] = {}


def _direct_imports(path: Path, package: str | None) -> list[tuple[str, Path, str | None]]:
    """(module name, file, package) of each project module the source at `path` imports (cosim itself is covered
    by the package version)."""
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size, package)
    if key in _IMPORTS:
        return _IMPORTS[key]
    names: list[str] = []
    try:
        tree = ast.parse(path.read_bytes())
    except (SyntaxError, ValueError):
        tree = ast.Module(body=[], type_ignores=[])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            try:
                base = importlib.util.resolve_name("." * node.level + (node.module or ""), package) \
                    if node.level else node.module or ""
            except (ImportError, ValueError):
                continue
            names += [base, *(f"{base}.{a.name}" for a in node.names)]
    found = []
    for name in dict.fromkeys(n for n in names if n and n.split(".")[0] != "cosim"):
        try:
            spec = importlib.util.find_spec(name)
        except Exception:        # a name that is a function, not a module; a broken package
            continue
        if spec is not None and spec.origin and Path(spec.origin).is_file() and _in_project(Path(spec.origin)):
            found.append((name, Path(spec.origin), spec.parent))
    _IMPORTS[key] = found
    return found


def project_modules(roots: list[tuple[Path, str | None]]) -> list[tuple[str, Path]]:
    """(name, file) of every project module the modules at `roots` import, directly or not, in the order found."""
    seen: dict[Path, str] = {}
    todo = [(p, pkg) for p, pkg in roots if p.is_file()]
    while todo:
        path, package = todo.pop(0)
        for name, file, parent in _direct_imports(path, package):
            if file not in seen and all(file != p for p, _ in roots):
                seen[file] = name
                todo.append((file, parent))
    return [(name, file) for file, name in seen.items()]


def reload_project_modules(spec: Any) -> None:
    """Import again the project modules a component's class imports (deepest first), so that a build after their
    source changed does not use the old code (the class's own module is reloaded by the worker)."""
    import importlib

    for name, _ in reversed(project_modules(_class_module(spec))):
        if name in sys.modules:
            try:
                importlib.reload(sys.modules[name])
            except Exception:
                pass               # a failing import is reported by the build that follows


@functools.cache
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("exo-cosim")
    except PackageNotFoundError:
        return "unknown"


def run_fingerprint(scenario: Any, resolved: str, system: Any) -> str:
    """A hash of everything the runs of a scenario depend on besides their parameters: the resolved scenario
    (component configs merged), every file a component is read from or declares (FMUs, data, configs), the
    source of every Python component class and of the project modules it imports, the package version."""
    h = hashlib.sha256(f"exo-cosim {_version()}\0{resolved}".encode())
    for name, spec in scenario.components.items():
        for file in dict.fromkeys(_source_files(spec, system.component(name))):
            h.update(f"\0{name}\0{file.name}\0{_file_digest(file) if file.is_file() else 'missing'}".encode())
    return h.hexdigest()
