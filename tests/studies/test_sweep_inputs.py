"""A resumed sweep notices every input: a data file a component reads (`source = "x.csv"`), a file a Python
component declares it reads, a project module a component imports (not only the component's own module); and a
sweep folder moved as a whole resumes without rerunning anything (no absolute path in the fingerprint)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from cosim.studies.sweep import Sweep, load_sweep, run_sweep, shutdown_workers


@pytest.fixture(scope="module", autouse=True)
def _stop_worker_pools():
    yield
    shutdown_workers()


def journal(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]


def test_editing_a_data_file_makes_the_runs_that_read_it_stale(tmp_path, capsys):
    data = tmp_path / "x.csv"
    data.write_text("time,v\n0,1.0\n1,1.0\n")
    scenario = tmp_path / "s.toml"
    scenario.write_text('connections = ["d.v -> g.u"]\n[experiment]\nstop = 0.1\nstep = 0.01\n'
                        '[components.d]\nsource = "x.csv"\n[components.g]\nclass = "pycomps:Gain"\n')
    sw = Sweep(scenario, grid={"g.k": [2.0, 3.0]}, metrics={"y": "last(g.y)"})
    assert list(run_sweep(sw, out_dir=tmp_path / "out")["y"]) == [2.0, 3.0]
    data.write_text("time,v\n0,5.0\n1,5.0\n")             # the scenario and the components do not change
    again = run_sweep(sw, out_dir=tmp_path / "out")
    assert again.attrs["stale"] == 2 and list(again["y"]) == [10.0, 15.0]
    assert "2 finished runs are stale" in capsys.readouterr().err


def test_editing_a_module_a_component_imports_reruns_with_the_new_code(tmp_path, monkeypatch):
    package = tmp_path / "helper_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "numbers_used.py").write_text("SCALE = 1.0\n")
    (package / "comp.py").write_text(
        "from cosim.core.python_component import PythonComponent\n"
        "from .numbers_used import SCALE\n\n\n"
        "class Scaled(PythonComponent):\n"
        "    def __init__(self, name):\n"
        "        super().__init__(name)\n"
        "        self.declare('value', 'parameter', 1.0)\n"
        "        self.declare('y', 'output', 0.0)\n\n"
        "    def do_step(self, t, h):\n"
        "        self.y = SCALE * self.value\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    scenario = tmp_path / "c.toml"
    scenario.write_text('[experiment]\nstop = 0.1\nstep = 0.01\n[components.src]\nclass = "helper_pkg.comp:Scaled"\n')
    sw = Sweep(scenario, grid={"src.value": [1.0, 2.0]}, metrics={"y": "last(src.y)"})
    assert list(run_sweep(sw, out_dir=tmp_path / "out")["y"]) == [1.0, 2.0]
    (package / "numbers_used.py").write_text("SCALE = 10.0\n")     # comp.py is unchanged
    again = run_sweep(sw, out_dir=tmp_path / "out")
    assert again.attrs["stale"] == 2 and list(again["y"]) == [10.0, 20.0]
    assert run_sweep(sw, out_dir=tmp_path / "out").attrs["stale"] == 0


def test_a_file_a_component_declares_it_reads_is_in_the_fingerprint(tmp_path):
    (tmp_path / "table_comp.py").write_text(
        "from pathlib import Path\n"
        "from cosim.core.python_component import PythonComponent\n\n\n"
        "class Table(PythonComponent):\n"
        "    def __init__(self, name):\n"
        "        super().__init__(name)\n"
        "        self.declare('y', 'output', 0.0)\n\n"
        "    def input_files(self):\n"
        "        return ['table.txt']\n\n"
        "    def do_step(self, t, h):\n"
        "        self.y = float((Path(__file__).parent / 'table.txt').read_text())\n")
    (tmp_path / "table.txt").write_text("4.0")
    scenario = tmp_path / "t.toml"
    scenario.write_text('[experiment]\nstop = 0.1\nstep = 0.01\n[components.tab]\nclass = "table_comp.py:Table"\n'
                        '[components.c]\nclass = "pycomps:Constant"\n')
    sw = Sweep(scenario, grid={"c.value": [1.0]}, metrics={"y": "last(tab.y)"})
    assert list(run_sweep(sw, out_dir=tmp_path / "out")["y"]) == [4.0]
    (tmp_path / "table.txt").write_text("7.0")
    again = run_sweep(sw, out_dir=tmp_path / "out")
    assert again.attrs["stale"] == 1 and list(again["y"]) == [7.0]


def test_a_sweep_folder_moved_as_a_whole_resumes_without_rerunning(tmp_path):
    folder = tmp_path / "study"
    (folder / "configs").mkdir(parents=True)
    (folder / "data.csv").write_text("time,v\n0,1.0\n1,1.0\n")
    (folder / "configs" / "gain.toml").write_text('class = "pycomps:Gain"\nparameters = { k = 2.0 }\n')
    (folder / "s.toml").write_text('connections = ["d.v -> g.u"]\n[experiment]\nstop = 0.1\nstep = 0.01\n'
                                   '[components.d]\nsource = "data.csv"\n[components.g]\nconfig = "configs/gain.toml"\n'
                                   '[output]\ncsv = "results/s.csv"\n[[events]]\ntime = 0.05\nset = { "g.k" = 3.0 }\n')
    (folder / "sw.toml").write_text('scenario = "s.toml"\noutput = "out"\n[grid]\n"g.k" = [1.0, 2.0]\n'
                                    '[metrics]\ny = "last(g.y)"\n')
    first = run_sweep(load_sweep(folder / "sw.toml"))
    assert len(journal(folder / "out")) == 2
    moved = tmp_path / "elsewhere" / "deeper" / "study"
    moved.parent.mkdir(parents=True)
    shutil.move(folder, moved)
    again = run_sweep(load_sweep(moved / "sw.toml"))
    assert again.attrs["stale"] == 0 and len(journal(moved / "out")) == 2
    assert list(again["fingerprint"]) == list(first["fingerprint"])


def test_a_sweep_of_an_ssp_package_resumes_without_rerunning(tmp_path, build_test_fmu):
    from cosim.cli import main

    scenario = tmp_path / "g.toml"
    scenario.write_text('[experiment]\nstop = 0.1\nstep = 0.01\n[components.g]\n'
                        f'fmu = "{build_test_fmu("gain").as_posix()}"\n')
    assert main(["export-ssp", str(scenario), "-o", str(tmp_path / "g.ssp")]) == 0
    sw = Sweep(tmp_path / "g.ssp", grid={"g.k": [1.0, 2.0]}, metrics={"y": "last(g.y)"})
    run_sweep(sw, out_dir=tmp_path / "out")
    again = run_sweep(sw, out_dir=tmp_path / "out")    # each load extracts the package to a new temporary folder
    assert again.attrs["stale"] == 0 and len(journal(tmp_path / "out")) == 2
