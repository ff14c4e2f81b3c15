"""Start-up: registering the sub-commands loads no plug-in's heavy modules, and a short command loads no library it
does not use. Checked on sys.modules in a fresh interpreter (the times themselves: benchmarks/startup.py)."""
from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from cosim.cli.plugins import ENTRY_POINT_GROUP

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("scipy", "matplotlib", "pandas", "numba", "dask", "distributed", "exo.report")

PROBE = """
import json, sys
sys.argv = ["cosim", *json.loads(sys.argv[1])]
from cosim.cli import main
try:
    code = main()
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def loaded_by(*argv: str, cwd: Path | None = None) -> tuple[str, list[str]]:
    """The output before the probe's line, and the modules `cosim ARGV` has loaded when it returns."""
    p = subprocess.run([sys.executable, "-c", PROBE, json.dumps(argv)], capture_output=True, text=True, cwd=cwd)
    *out, last = p.stdout.splitlines()
    result = json.loads(last)
    assert result["code"] in (0, None), p.stderr
    return "\n".join(out), result["modules"]


def heavy(modules: list[str], extra: tuple[str, ...] = ()) -> list[str]:
    return [m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY + extra)]


@pytest.fixture(scope="module", autouse=True)
def installed_entry_points_are_current():
    """An install made before the plug-ins moved still names the old registration modules; it runs, but slowly."""
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][ENTRY_POINT_GROUP]
    installed = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    if installed != declared:
        pytest.skip(f"the installed entry points {installed} are not pyproject.toml's {declared}: pip install -e .")


def test_version_loads_no_plugin_module_and_no_numpy():
    out, modules = loaded_by("--version")
    assert out.startswith("cosim ")
    assert heavy(modules, extra=("numpy", "fmpy", "fmus.build")) == []


@pytest.mark.parametrize("command, options", [(None, ["run", "report", "build-fmus"]),
                                              ("report", ["--quick", "--resume", "--scheduler"]),
                                              ("build-fmus", ["--fmi-version", "--force"])])
def test_help_is_complete_without_loading_what_the_commands_run(command, options):
    out, modules = loaded_by(*([command] if command else []), "--help")
    assert all(o in out for o in options), out
    assert heavy(modules, extra=("numpy", "fmpy", "fmus.build")) == []


def test_a_one_step_run_of_python_components_loads_no_fmpy_no_ssp_and_no_plugin(tmp_path):
    (tmp_path / "one.py").write_text("from cosim import PythonComponent\n\n\nclass One(PythonComponent):\n"
                                     "    def __init__(self, name):\n        super().__init__(name)\n"
                                     "        self.declare('y', 'output', 1.0)\n\n"
                                     "    def do_step(self, t, h):\n        pass\n")
    (tmp_path / "one.toml").write_text('[experiment]\nstop = 0.01\nstep = 0.01\n[components.one]\n'
                                       'class = "one.py:One"\n[output]\ncsv = "one.csv"\n')
    _, modules = loaded_by("run", "one.toml", "--quiet", cwd=tmp_path)
    assert (tmp_path / "one.csv").read_text().splitlines() == ["time,one.y", "0,1", "0.01,1"]
    assert heavy(modules, extra=("fmpy", "fmus.build", "cosim.formats.ssp_import", "cosim.formats.ssp_export")) == []


def test_validating_a_paper_scenario_loads_no_plugin_and_scipy_only_with_numba_for_the_compiled_components():
    """The shipped scenario runs the compiled components: numba (which imports SciPy) is their machine code; with
    the plain components nothing heavy loads. fmus.build and FMPy do load: the plant FMUs are builtin: references."""
    scenario = str(ROOT / "scenarios" / "paper_smc_2hz.toml")
    out, modules = loaded_by("validate", scenario, "--no-compiled-components")
    assert "paper_smc_2hz.toml: OK" in out
    assert heavy(modules) == []
    out, modules = loaded_by("validate", scenario)
    assert "paper_smc_2hz.toml: OK" in out
    assert {m.partition(".")[0] for m in heavy(modules)} == {"numba", "scipy"}
