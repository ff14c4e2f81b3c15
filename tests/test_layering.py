"""The engine's layers point down only: no import cycle, no engine -> application import, modules of a readable size.

Every `.py` of cosim/, fmus/, components/ and exo/ is parsed with `ast.walk`, so imports inside functions count as
much as the ones at the top of a file (a function-local import hides a cycle until someone moves it up). Layers
(README "Architecture"): core 0; master and fmi 1 (siblings that never import each other); formats 2; studies 3;
cli 4. The application (fmus, components, exo) may import cosim; cosim never imports it.
"""
from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.core.graph import strongly_connected_components
from paths import ROOT

PACKAGES = ("cosim", "fmus", "components", "exo")
APPLICATION = ("fmus", "components", "exo")
LEVELS = {"core": 0, "master": 1, "fmi": 1, "formats": 2, "studies": 3, "cli": 4}
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
ENTRY_POINT_GROUPS = ("cosim.commands", "cosim.fmu_resolvers")


def _modules(root: Path = ROOT) -> dict[str, Path]:
    mods = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).with_suffix("")
            mods[".".join(rel.parts).removesuffix(".__init__")] = path
    return mods


MODULES = _modules()
# Dynamic imports the walk cannot resolve, each with why it is not an edge between the layers.
DYNAMIC_IMPORTS = {
    "cosim": "the lazy names, each an edge to the module in `_NAMES`",
    "cosim.core.loading": "a scenario's `module:Class` of user code",
    "cosim.formats.fmu_export": "the user's Python component, packed into an FMU",
}


def _lazy_names(tree: ast.Module) -> list[str]:
    """The modules a lazy package `__init__` loads by name (PEP 562): the string values of its `_NAMES` dict."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_NAMES" for t in node.targets):
            return [v.value for v in node.value.values if isinstance(v, ast.Constant)]
    return []


def _dynamic_target(node: ast.AST) -> ast.expr | None:
    """The argument of an `import_module(...)` / `importlib.import_module(...)` / `__import__(...)` call."""
    if isinstance(node, ast.Call) and node.args:
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        if name in ("import_module", "__import__"):
            return node.args[0]
    return None


def _imports(name: str, path: Path, modules: dict[str, Path] = MODULES) -> dict[str, int]:
    """The modules `name` imports (module level, inside functions, `import_module("literal")`, and the names a
    lazy `__init__` loads), each with the line of its first import; a dynamic import of a computed name is
    reported as the target "?"."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: dict[str, int] = {}
    if path.name == "__init__.py":
        for target in _lazy_names(tree):
            found.setdefault(target, 1)
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        elif (arg := _dynamic_target(node)) is not None:
            literal = isinstance(arg, ast.Constant) and isinstance(arg.value, str)
            targets = [arg.value if literal else "?"]
        for target in targets:
            while target and target not in modules and target.split(".")[0] in PACKAGES:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.setdefault(target, node.lineno)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _where(a: str, b: str, graph: dict[str, dict[str, int]] = GRAPH, modules: dict[str, Path] = MODULES) -> str:
    path = modules[a]
    root = path.parents[len(a.split(".")) - (path.name != "__init__.py")]
    return f"{path.relative_to(root)}:{graph[a][b]} imports {b}"


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module: the import cycles."""
    nodes = sorted(graph)
    edges = [(a, b) for a in nodes for b in sorted(graph[a]) if b in graph]
    return sorted(sorted(c) for c in strongly_connected_components(nodes, edges) if len(c) > 1)


def _engine(name: str) -> bool:
    return name == "cosim" or name.startswith("cosim.")


def _layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LEVELS else None


def _cycle_report(graph: dict[str, dict[str, int]], modules: dict[str, Path] = MODULES) -> list[str]:
    graph = {m: {t: line for t, line in graph[m].items() if t in modules} for m in modules}
    lines = []
    for cycle in _cycles(graph):
        members = set(cycle)
        lines.append(" <-> ".join(cycle) + ": " + "; ".join(
            _where(a, b, graph, modules) for a in cycle for b in sorted(graph[a]) if b in members))
    return lines


def _root_imports(graph: dict[str, dict[str, int]], modules: dict[str, Path] = MODULES) -> list[str]:
    """Engine modules that import from the package root `cosim`: its lazy `__init__` loads the engine, so such an
    import is a runtime cycle whatever the graph says (and hides the module it really needs)."""
    return [_where(m, "cosim", graph, modules) for m in modules if _engine(m) and m != "cosim" and "cosim" in graph[m]]


def _dynamic_imports(graph: dict[str, dict[str, int]], modules: dict[str, Path] = MODULES) -> list[str]:
    return [_where(m, "?", graph, modules) + " (a computed name: the walk cannot see the edge)"
            for m in modules if "?" in graph[m] and m not in DYNAMIC_IMPORTS]


def _tree(tmp_path: Path, files: dict[str, str]) -> tuple[dict[str, Path], dict[str, dict[str, int]]]:
    """A small package tree under tmp_path (file path -> source), its modules and import graph."""
    for rel, source in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(source)
    modules = _modules(tmp_path)
    return modules, {m: _imports(m, p, modules) for m, p in modules.items()}


LAZY_ROOT = 'from importlib import import_module\n_NAMES = {"System": "cosim.core.system"}\n'


def test_the_walk_sees_function_local_imports(tmp_path):
    """The measurement itself: a relative import inside a function is an edge, resolved to its module."""
    modules, graph = _tree(tmp_path, {
        "cosim/__init__.py": "", "cosim/core/__init__.py": "", "cosim/core/errors.py": "",
        "cosim/core/graph.py": "def f():\n    from .errors import ConfigError\n",
        "cosim/core/system.py": "def g():\n    import cosim.core.graph\n"})
    assert graph["cosim.core.graph"] == {"cosim.core.errors": 2}
    assert graph["cosim.core.system"] == {"cosim.core.graph": 2}
    assert any(name.startswith("cosim.core") for name in MODULES), "the layered packages are missing"
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]


def test_the_walk_catches_an_import_of_the_lazy_package_root(tmp_path):
    """`from cosim import System` inside cosim: an edge to the root, whose lazy `__init__` loads the module back."""
    modules, graph = _tree(tmp_path, {
        "cosim/__init__.py": LAZY_ROOT, "cosim/core/__init__.py": "",
        "cosim/core/system.py": "def f():\n    from cosim import System\n"})
    assert graph["cosim"] == {"cosim.core.system": 1, "importlib": 1}
    assert _root_imports(graph, modules) == ["cosim/core/system.py:2 imports cosim"]
    assert _cycle_report(graph, modules) == ["cosim <-> cosim.core.system: cosim/__init__.py:1 imports "
                                             "cosim.core.system; cosim/core/system.py:2 imports cosim"]


def test_the_walk_catches_dynamic_imports(tmp_path):
    """`import_module("...")` and `__import__("...")` are edges; a computed name is reported."""
    modules, graph = _tree(tmp_path, {
        "cosim/__init__.py": "", "cosim/core/__init__.py": "", "cosim/cli/__init__.py": "",
        "cosim/cli/run.py": "",
        "cosim/core/a.py": "import importlib\ndef f():\n    return importlib.import_module('cosim.cli.run')\n",
        "cosim/core/b.py": "def f(n):\n    return __import__(n)\n"})
    assert graph["cosim.core.a"] == {"importlib": 1, "cosim.cli.run": 3}
    assert _dynamic_imports(graph, modules) == [
        "cosim/core/b.py:2 imports ? (a computed name: the walk cannot see the edge)"]
    assert _layer_report(graph, modules) == ["cosim/core/a.py:3 imports cosim.cli.run (core is level 0, cli level 4)"]


def test_no_import_cycle():
    lines = _cycle_report(GRAPH)
    assert not lines, "import cycles:\n" + "\n".join(lines)


def test_the_engine_does_not_import_from_the_lazy_package_root():
    bad = _root_imports(GRAPH)
    assert not bad, "imports of the package root `cosim` inside the engine (import the module itself):\n" + "\n".join(bad)


def test_no_dynamic_import_hides_an_edge():
    bad = _dynamic_imports(GRAPH)
    assert not bad, "dynamic imports of computed names:\n" + "\n".join(bad)


def test_the_engine_imports_nothing_of_the_application():
    bad = [_where(m, t) for m in MODULES if _engine(m) for t in GRAPH[m] if t.split(".")[0] in APPLICATION]
    assert not bad, "engine -> application imports:\n" + "\n".join(bad)


def _layer_report(graph: dict[str, dict[str, int]], modules: dict[str, Path] = MODULES) -> list[str]:
    bad = []
    for m in modules:
        here = _layer(m)
        if here is None:
            continue
        for t in graph[m]:
            there = _layer(t)
            if there is None or there == here:
                continue
            if LEVELS[there] >= LEVELS[here]:
                bad.append(f"{_where(m, t, graph, modules)} ({here} is level {LEVELS[here]}, {there} level {LEVELS[there]})")
    return bad


def test_each_layer_imports_only_layers_below_it():
    bad = _layer_report(GRAPH)
    assert not bad, "imports that do not point down:\n" + "\n".join(bad)


def _unbound_exports(source: str) -> list[str]:
    """Names in a module's `__all__` (or a lazy `_NAMES`) the module does not bind: `import *` raises on them.
    A repeated key of `_NAMES` counts too (the later one silently wins)."""
    tree = ast.parse(source)
    bound: set[str] = set()
    exported: list[str] = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            bound.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            bound.update(t.id for t in targets if isinstance(t, ast.Name))
            if any(isinstance(t, ast.Name) and t.id == "_NAMES" for t in targets):
                keys = [k.value for k in node.value.keys]
                exported += [f"{k} (repeated in _NAMES)" for k in sorted(set(keys)) if keys.count(k) > 1]
                bound.update(keys)
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) \
                    and isinstance(node.value, (ast.List, ast.Tuple)):
                exported += [e.value for e in node.value.elts if isinstance(e, ast.Constant)]
    lazy = "__getattr__" in bound   # PEP 562: names loaded on first use, from modules the walk checks
    return [n for n in exported if n not in bound and not (lazy and not n.endswith("(repeated in _NAMES)"))]


def test_the_export_check_catches_a_stale_all_and_a_repeated_lazy_name():
    assert _unbound_exports("from a import b\ndef f(): ...\n__all__ = ['b', 'f', 'gone']\n") == ["gone"]
    assert _unbound_exports("_NAMES = {'x': 'm', 'x': 'm'}\n__all__ = sorted(_NAMES)\n") == ["x (repeated in _NAMES)"]


def test_every_name_a_module_exports_exists():
    """`from cosim.master.execution import *` works: each name of `__all__` is bound in its module."""
    bad = [f"{MODULES[m].relative_to(ROOT)}: {n}" for m in MODULES for n in _unbound_exports(MODULES[m].read_text())]
    assert not bad, "exported names the module does not define:\n" + "\n".join(bad)


def _private_imports(name: str, path: Path, modules: dict[str, Path] = MODULES) -> list[str]:
    """`from m import _x` and `m._x` of another project module: a private name used across a module boundary."""
    tree = ast.parse(path.read_text())
    aliases = {}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in PACKAGES:
            found += [f"{node.lineno}: from {node.module} import {a.name}" for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]
            aliases.update({a.asname or a.name: node.module for a in node.names})
        elif isinstance(node, ast.Import):
            aliases.update({(a.asname or a.name).split(".")[0]: a.name for a in node.names
                            if a.name.split(".")[0] in PACKAGES})
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__") \
                and isinstance(node.value, ast.Name) and node.value.id in aliases:
            found.append(f"{node.lineno}: {ast.unparse(node)}")
    return [f"{path.relative_to(path.parents[len(name.split('.')) - (path.name != '__init__.py')])}:{f}"
            for f in found]


def test_the_private_import_check_catches_both_forms(tmp_path):
    modules, _ = _tree(tmp_path, {"cosim/__init__.py": "", "cosim/core/__init__.py": "", "cosim/core/a.py": "",
                                  "cosim/core/b.py": "from cosim.core.a import _x, y\nimport cosim.core.a as a\n"
                                                     "def f():\n    return a._z\n"})
    assert _private_imports("cosim.core.b", modules["cosim.core.b"], modules) == [
        "cosim/core/b.py:1: from cosim.core.a import _x", "cosim/core/b.py:4: a._z"]


def test_no_private_name_is_imported_across_modules():
    bad = [line for m in MODULES for line in _private_imports(m, MODULES[m])]
    assert not bad, "private names imported from another module (make them public there):\n" + "\n".join(bad)


def test_importing_the_fmu_builder_loads_no_engine_and_no_numpy():
    """`fmus.build` needs one error class: lazy `cosim/__init__.py` keeps it from loading the engine and numpy."""
    code = "import fmus.build, sys; print(sorted(m for m in sys.modules if m.startswith(('cosim', 'numpy'))))"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=True).stdout
    loaded = set(ast.literal_eval(out.strip()))
    assert loaded <= {"cosim", "cosim.core", "cosim.core.compiler", "cosim.core.errors", "cosim.fmi", "cosim.fmi.archive"}, loaded


def _function_lengths(path: Path):
    lines = path.read_text().splitlines()
    for node in ast.walk(ast.parse("\n".join(lines), str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            reason = lines[first - 2].strip() if first >= 2 else ""
            yield node, node.end_lineno - node.lineno + 1, reason.startswith("# long:")


@pytest.mark.parametrize("name", sorted(m for m in MODULES if _engine(m)))
def test_engine_modules_and_functions_are_of_a_readable_size(name):
    path = MODULES[name]
    text = path.read_text()
    n = len(text.splitlines())
    excused = any(line.startswith("# long module:") for line in text.splitlines()[:40])
    assert n <= MAX_MODULE_LINES or excused, (f"{path.relative_to(ROOT)}: {n} lines (at most {MAX_MODULE_LINES}, "
                                              "or a '# long module: <reason>' line near the top)")
    long = [f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {length} lines"
            for node, length, excused in _function_lengths(path) if length > MAX_FUNCTION_LINES and not excused]
    assert not long, (f"functions over {MAX_FUNCTION_LINES} lines without a '# long: <reason>' line before them:\n"
                      + "\n".join(long))


def _component_members(modules: dict[str, Path] = MODULES) -> set[str]:
    """The names the component classes (Component and every class deriving from it, by base name) define:
    methods, class attributes and `self.x = ...` attributes."""
    classes = [node for path in modules.values() for node in ast.walk(ast.parse(path.read_text()))
               if isinstance(node, ast.ClassDef)]
    family, grown = {"Component"}, True
    while grown:
        bases = {c.name for c in classes if c.name not in family
                 and any((b.id if isinstance(b, ast.Name) else getattr(b, "attr", "")) in family for b in c.bases)}
        family |= bases
        grown = bool(bases)
    names = set()
    for c in (c for c in classes if c.name in family):
        for node in ast.walk(c):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                    if isinstance(t, ast.Name):
                        names.add(t.id)
                    elif isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self":
                        names.add(t.attr)
    return {n for n in names if not n.startswith("__")}


def _probes(path: Path, members: set[str]) -> list[tuple[int, str]]:
    """(line, call) of each probe of another object's members: hasattr(x, "m") and getattr(x, "m"[, default])
    with m a component member and x not self, and every vars(...)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
            continue
        fn, args = node.func.id, node.args
        if fn == "vars":
            found.append((node.lineno, ast.unparse(node)))
        elif fn in ("hasattr", "getattr") and len(args) >= 2 and isinstance(args[1], ast.Constant) \
                and args[1].value in members and not (isinstance(args[0], ast.Name) and args[0].id in ("self", "cls")):
            found.append((node.lineno, ast.unparse(node)))
    return found


MEMBERS = _component_members()
# Probes allowed for now, each with the reason and the change that removes it.
PROBES_ALLOWED = {
    "cosim/fmi/isolation/worker.py: getattr(exc, 'time', None)": "an exception's time, not a component's member",
    "cosim/core/interrupts.py: getattr(obj, 'name', None)": "a frame walk: any object with a name and a do_step "
                                                            "(a PythonFMU slave too), not only components",
    "cosim/core/interrupts.py: hasattr(obj, 'do_step')": "the same frame walk",
}


def _probe_report(modules: dict[str, Path], members: set[str], root: Path = ROOT) -> list[str]:
    found = [(f"{modules[m].relative_to(root)}", line, call) for m in modules if _engine(m)
             for line, call in _probes(modules[m], members)]
    return [f"{path}:{line}: {call}" for path, line, call in found if f"{path}: {call}" not in PROBES_ALLOWED]


def test_the_probe_check_catches_hasattr_getattr_and_vars(tmp_path):
    modules, _ = _tree(tmp_path, {
        "cosim/__init__.py": "", "cosim/core/__init__.py": "",
        "cosim/core/component.py": "class Component:\n    def reset(self): ...\n",
        "cosim/fmi/__init__.py": "",
        "cosim/fmi/me.py": "from cosim.core.component import Component\nclass ME(Component):\n"
                           "    def limit_tolerance(self, t): self.rtol = t\n",
        "cosim/master/__init__.py": "",
        "cosim/master/x.py": "def f(c, cls):\n    hasattr(c, 'rtol')\n    getattr(c, 'limit_tolerance', None)\n"
                             "    any('reset' in vars(k) for k in type(c).__mro__)\n    getattr(c, 'other', 1)\n"})
    members = _component_members(modules)
    assert {"reset", "limit_tolerance", "rtol"} <= members
    assert _probe_report(modules, members, tmp_path) == [
        "cosim/master/x.py:2: hasattr(c, 'rtol')", "cosim/master/x.py:3: getattr(c, 'limit_tolerance', None)",
        "cosim/master/x.py:4: vars(k)"]


def test_the_engine_does_not_probe_components_for_their_members():
    """Every method the engine calls is declared on Component with a default: no hasattr / getattr(comp, "...")
    probes of a component's members and no vars() walk of its classes."""
    assert {"reset", "status_error", "limit_tolerance", "integration_note"} <= MEMBERS
    bad = _probe_report(MODULES, MEMBERS)
    assert not bad, "probes of the component contract:\n" + "\n".join(bad)


def test_the_module_paths_named_in_the_docs_exist():
    """README.md and docs/ name modules by path (`cosim/master/step.py`, `core/system.py` in the Architecture
    table): each one exists, so the docs follow the code when a module moves."""
    named = re.compile(r"`((?:cosim/)?(?:core|master|fmi|formats|studies|cli)/[\w/]*\.py|cosim/[\w/]+\.py)`")
    missing = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for i, line in enumerate(doc.read_text().splitlines(), 1):
            for path in named.findall(line):
                full = ROOT / (path if path.startswith("cosim/") else f"cosim/{path}")
                if not full.exists():
                    missing.append(f"{doc.relative_to(ROOT)}:{i}: {path}")
    assert not missing, "modules named in the docs that do not exist:\n" + "\n".join(missing)


def test_the_dotted_module_names_in_the_docs_exist():
    """`cosim.fmi.mapping.RenamedComponent` in the docs: the module exists and holds the name."""
    dotted = re.compile(r"`(cosim(?:\.\w+)+)")
    missing = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for i, line in enumerate(doc.read_text().splitlines(), 1):
            for name in dotted.findall(line):
                if name in ENTRY_POINT_GROUPS:
                    continue
                parts = name.split(".")
                k = max(n for n in range(1, len(parts) + 1) if ".".join(parts[:n]) in MODULES)
                rest = parts[k:]
                if rest and not re.search(rf"\b{re.escape(rest[0])}\b", MODULES[".".join(parts[:k])].read_text()):
                    missing.append(f"{doc.relative_to(ROOT)}:{i}: {name}")
    assert not missing, "names in the docs that their module does not hold:\n" + "\n".join(missing)


@pytest.mark.parametrize("name", ["cosim.master.simulation:simulate", "cosim.studies.sweep:run_sweep",
                                  "cosim.core.component:Component"])
def test_the_public_entry_points_document_every_parameter(name):
    """A "Parameters" section that names each parameter of the signature (for Component: what a subclass sets)."""
    import importlib
    import inspect

    module, _, attr = name.partition(":")
    obj = getattr(importlib.import_module(module), attr)
    doc = inspect.getdoc(obj) or ""
    assert "Parameters\n----------" in doc, f"{name}: no Parameters section"
    section = doc.split("Parameters\n----------", 1)[1]
    names = (["name", "capabilities", "model_description"] if inspect.isclass(obj) else
             [p for p in inspect.signature(obj).parameters])
    missing = [n for n in names if not re.search(rf"(^|[\s,]){n}[,:]", section, re.M)]
    assert not missing, f"{name}: parameters not documented: {missing}"
