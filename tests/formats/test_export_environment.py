"""Exported Python FMUs in another environment: declared requirements, a missing module named at instantiate,
each FMU's own modules in one process, and `export-fmu module:Class` from the module's folder."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from interop_tools import isolated

pytest.importorskip("pythonfmu")
from paths import ROOT


BLOCK = """
from cosim import PythonComponent

class Block(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)
    def do_step(self, t, h):
        self.y = {expression}
"""


def _cosim(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


def _package(folder: Path, expression: str, header: str = "") -> Path:
    """A package `blocks` (the same name in every folder) with one component."""
    (folder / "blocks").mkdir(parents=True)
    (folder / "blocks" / "__init__.py").write_text("")
    (folder / "blocks" / "block.py").write_text(header + textwrap.dedent(BLOCK.format(expression=expression)))
    return folder


def _run_two(paths: list[str]) -> list[float]:
    from cosim.fmi.cosimulation import FMUComponent

    outputs = []
    comps = [FMUComponent(f"m{k}", p) for k, p in enumerate(paths)]
    for comp in comps:
        comp.instantiate()
        comp.setup(0.0, 1.0)
        comp.enter_initialization()
        comp.set({"u": 3.0})
        comp.exit_initialization()
    for comp in comps:
        comp.do_step(0.0, 0.1)
        outputs.append(comp.get(["y"])[0])
    return outputs


def test_two_fmus_with_same_package_name_keep_their_own_modules(tmp_path: Path) -> None:
    fmus = []
    for name, expression in (("double", "2.0 * self.u"), ("shift", "self.u + 1.0")):
        folder = _package(tmp_path / name, expression)
        result = _cosim("export-fmu", "blocks.block:Block", "-o", str(tmp_path / f"{name}.fmu"), cwd=folder)
        assert result.returncode == 0, result.stderr   # importable from the current folder (issue item 13)
        fmus.append(str(tmp_path / f"{name}.fmu"))
    assert isolated(_run_two, fmus) == [6.0, 4.0]
    assert isolated(_run_two, fmus[::-1]) == [4.0, 6.0]


INSTANTIATE = """
import sys
from cosim.core.errors import CosimError
from cosim.fmi.cosimulation import FMUComponent
comp = FMUComponent("needy", sys.argv[1], logging=sys.argv[2] == "on")
try:
    comp.instantiate()
except CosimError as exc:
    print(exc)
comp.free()
"""


def _instantiate(path: Path, logging: str) -> subprocess.CompletedProcess:
    """Instantiate in a fresh process (a PythonFMU process may abort at exit: docs/interop.md)."""
    return subprocess.run([sys.executable, "-c", INSTANTIATE, str(path), logging], capture_output=True, text=True,
                          timeout=120)


def test_requirements_are_declared_and_a_missing_module_is_named(tmp_path: Path) -> None:
    deps = tmp_path / "deps"
    deps.mkdir()
    (deps / "fancy_dep.py").write_text("FACTOR = 2.0\n")
    folder = _package(tmp_path / "src", "fancy_dep.FACTOR * scipy.special.erf(self.u)",
                      header="import scipy.special\nimport fancy_dep\n")
    out = tmp_path / "needy.fmu"
    result = _cosim("export-fmu", "blocks.block:Block", "-o", str(out), cwd=folder, env={"PYTHONPATH": str(deps)})
    assert result.returncode == 0, result.stderr
    requirements = zipfile.ZipFile(out).read("resources/requirements.txt").decode()
    import numpy
    import scipy

    assert f"scipy=={scipy.__version__}" in requirements and f"numpy=={numpy.__version__}" in requirements
    assert "# fancy_dep: imported, but from no installed distribution" in requirements
    named = "blocks.block:Block: the Python running this FMU"
    logged = _instantiate(out, "on")   # a process without fancy_dep on its path
    assert "fmi2Instantiate failed" in logged.stdout and "FMU log: [Fatal]" in logged.stdout
    assert f"{named} ({sys.executable}) cannot import 'fancy_dep'" in logged.stdout and "requirements.txt" in logged.stdout
    quiet = _instantiate(out, "off")   # the host's logging off: PythonFMU forwards nothing, stderr still names it
    assert "cannot import 'fancy_dep'" in quiet.stderr


def test_help_documents_the_file_form() -> None:
    result = _cosim("export-fmu", "--help", cwd=ROOT)
    text = " ".join(result.stdout.split())
    assert "file.py:ClassName" in text and "current folder" in text


def test_a_file_py_class_from_its_folder(tmp_path: Path) -> None:
    (tmp_path / "mygain.py").write_text(textwrap.dedent(BLOCK.format(expression="5.0 * self.u")))
    for target in ("mygain:Block", "mygain.py:Block"):
        result = _cosim("export-fmu", target, "-o", str(tmp_path / "g.fmu"), cwd=tmp_path)
        assert result.returncode == 0, result.stderr
        assert isolated(_run_two, [str(tmp_path / "g.fmu")]) == [15.0]
