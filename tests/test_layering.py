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
# Probes of component methods the contract (cosim.core.component.Component) declares with a default.
ENTRY_POINT_GROUPS = ("cosim.commands", "cosim.fmu_resolvers")
PROBED = ("status_error", "reset", "warnings_note", "to_inner", "inline", "model_description", "capabilities",
          "log_tail", "inner_names")


def _modules() -> dict[str, Path]:
    mods = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            mods[".".join(rel.parts).removesuffix(".__init__")] = path
    return mods


MODULES = _modules()


def _imports(name: str, path: Path) -> dict[str, int]:
    """The modules `name` imports (module level and inside functions), each with the line of its first import."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: dict[str, int] = {}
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
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        for target in targets:
            while target and target not in MODULES and target.split(".")[0] in PACKAGES:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.setdefault(target, node.lineno)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _where(a: str, b: str) -> str:
    return f"{MODULES[a].relative_to(ROOT)}:{GRAPH[a][b]} imports {b}"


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


def test_the_walk_sees_function_local_imports():
    """The measurement itself: a relative import inside a function is an edge, resolved to its module."""
    source = "def f():\n    from .errors import ConfigError\n    import cosim.core.graph\n"
    tree = ast.parse(source)
    local = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert len(local) == 2
    assert any(name.startswith("cosim.core") for name in MODULES), "the layered packages are missing"
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    graph = {m: {t: line for t, line in GRAPH[m].items() if t in MODULES} for m in MODULES}
    cycles = _cycles(graph)
    lines = []
    for cycle in cycles:
        members = set(cycle)
        lines.append(" <-> ".join(cycle) + ": " + "; ".join(
            _where(a, b) for a in cycle for b in sorted(GRAPH[a]) if b in members))
    assert not cycles, "import cycles:\n" + "\n".join(lines)


def test_the_engine_imports_nothing_of_the_application():
    bad = [_where(m, t) for m in MODULES if _engine(m) for t in GRAPH[m] if t.split(".")[0] in APPLICATION]
    assert not bad, "engine -> application imports:\n" + "\n".join(bad)


def test_each_layer_imports_only_layers_below_it():
    bad = []
    for m in MODULES:
        here = _layer(m)
        if here is None:
            continue
        for t in GRAPH[m]:
            there = _layer(t)
            if there is None or there == here:
                continue
            if LEVELS[there] >= LEVELS[here]:
                bad.append(f"{_where(m, t)} ({here} is level {LEVELS[here]}, {there} level {LEVELS[there]})")
    assert not bad, "imports that do not point down:\n" + "\n".join(bad)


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


def test_the_engine_does_not_probe_components_for_contract_methods():
    """Every method the engine calls is declared on Component with a default: no getattr(comp, "...") probes."""
    probe = re.compile(r"""getattr\([^,()]+,\s*["'](%s)["']""" % "|".join(PROBED))
    bad = [f"{MODULES[m].relative_to(ROOT)}:{i}: {line.strip()}"
           for m in MODULES if _engine(m)
           for i, line in enumerate(MODULES[m].read_text().splitlines(), 1) if probe.search(line)]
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
