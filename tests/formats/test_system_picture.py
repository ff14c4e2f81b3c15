"""`cosim graph`: the DOT text lists every component, connection, conversion and the stepping order; PNG/SVG files."""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from exo.report.figures import system_figure
from cosim.formats.load import load_scenario
from cosim.formats.diagram import describe, scenario_picture, to_dot


# src feeds a loop a <-> b, b feeds sink. The graph puts src first and sink last whatever the declaration order;
# inside the loop the declaration order holds (b before a).
from paths import ROOT
SCENARIO = """
connections = [
    "src.y -> a.u",
    { from = "a.y", to = "b.u", gain = 2.5, offset = -0.5 },
    "b.y -> a.k",
    "b.y -> sink.u",
]

[experiment]
stop = 0.1
step = 0.01

[components.sink]
class = "blocks.py:Gain"

[components.b]
class = "blocks.py:Gain"

[components.a]
class = "blocks.py:Sum"

[components.src]
class = "blocks.py:Gain"
"""

BLOCKS = """
from cosim import PythonComponent

class Gain(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("y", "output", 0.0)
    def do_step(self, t, h):
        self.y = self.u

class Sum(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("k", "input", 0.0)
        self.declare("y", "output", 0.0)
    def do_step(self, t, h):
        self.y = self.u + self.k
"""


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "loop.toml"
    path.write_text(textwrap.dedent(SCENARIO))
    (tmp_path / "blocks.py").write_text(BLOCKS)
    return path


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=ROOT, capture_output=True, text=True)


def test_dot_lists_components_connections_conversions_order_and_loop(scenario: Path, tmp_path: Path) -> None:
    result = _cli("graph", str(scenario), "-o", str(tmp_path / "sys.dot"))
    assert result.returncode == 0, result.stderr
    dot = (tmp_path / "sys.dot").read_text(encoding="utf-8")
    nodes = dict(re.findall(r'^  "(\w+)" \[label="(\d+)\. ', dot, flags=re.M))
    assert nodes == {"src": "1", "b": "2", "a": "3", "sink": "4"}
    edges = re.findall(r'^  "(\w+)" -> "(\w+)" \[label="([^"]*)"', dot, flags=re.M)
    assert edges == [("src", "a", "y -> u"), ("a", "b", "y -> u\\n\u00d7 2.5 + -0.5"), ("b", "a", "y -> k"),
                     ("b", "sink", "y -> u")]
    loop = re.search(r'subgraph cluster_loop1 \{\n    label="loop 1: b -> a -> b";[^\n]*\n((?:    "\w+".*\n)+)  \}', dot)
    assert loop is not None and re.findall(r'"(\w+)" \[', loop.group(1)) == ["b", "a"]
    assert 'label="3. a\\nin: u, k\\nout: y"' in dot
    assert dot.count('" -> "') == 4
    assert re.findall(r'^  "(\w+)" -> "(\w+)" .*, color=', dot, flags=re.M) == [("a", "b"), ("b", "a")]   # the loop


def test_png_and_svg_are_written_and_valid(scenario: Path, tmp_path: Path) -> None:
    for suffix in ("png", "svg"):
        result = _cli("graph", str(scenario), "-o", str(tmp_path / f"sys.{suffix}"))
        assert result.returncode == 0, result.stderr
    png = (tmp_path / "sys.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    import matplotlib.image

    assert matplotlib.image.imread(tmp_path / "sys.png").shape[0] > 200
    svg = ET.parse(tmp_path / "sys.svg").getroot()
    assert svg.tag == "{http://www.w3.org/2000/svg}svg"
    text = " ".join(t.text or "" for t in svg.iter("{http://www.w3.org/2000/svg}text"))
    for label in ("1. src", "2. b", "3. a", "4. sink", "\u00d7 2.5 + -0.5", "loop 1: b -> a -> b"):
        assert label in text
    first = (tmp_path / "sys.svg").read_bytes()
    scenario_picture(scenario, tmp_path / "again.svg")
    assert (tmp_path / "again.svg").read_bytes() == first   # deterministic


def test_bad_format_and_bad_scenario_are_clear_errors(scenario: Path, tmp_path: Path) -> None:
    result = _cli("graph", str(scenario), "-o", str(tmp_path / "sys.gif"))
    assert result.returncode == 2 and "one of .dot, .png, .svg, .pdf" in result.stderr
    result = _cli("graph", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "sys.png"))
    assert result.returncode == 2 and "missing.toml" in result.stderr


def test_the_exoskeleton_loop_and_the_report_picture(tmp_path: Path) -> None:
    path = ROOT / "scenarios" / "paper_smc_2hz.toml"
    system = load_scenario(path).build()
    try:
        pic = describe(system)
        dot = to_dot(pic)
    finally:
        for comp in system.components:
            comp.free()
    assert pic.order[0] == "reference" and pic.loops == [["sensor", "observer", "controller", "shank", "plant"]]
    assert dot.count('" -> "') == len(system.connections) == 17
    md = system_figure(path, tmp_path)
    assert (tmp_path / "system.png").stat().st_size > 5000 and "![" in md[2] and "(system.png)" in md[2]


@pytest.mark.parametrize("name", ["paper_smc_2hz", "rig_smc_2hz"])
def test_no_connection_label_hides_another_or_a_box(tmp_path: Path, monkeypatch, name: str) -> None:
    """The paper loop's `u -> u` label sat under the three F_d labels; each label now takes the first place along
    its arrow where it covers nothing (measured in the saved picture's layout)."""
    import matplotlib.pyplot as plt

    from cosim.cli import main
    from cosim.formats.diagram import _overlap

    figures = []
    monkeypatch.setattr(plt, "close", figures.append)
    assert main(["graph", str(ROOT / "scenarios" / f"{name}.toml"), "-o", str(tmp_path / "g.png")]) == 0
    fig = figures[-1]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    framed = [t for t in fig.axes[0].texts if t.get_bbox_patch() is not None]
    labels = [t.get_bbox_patch().get_window_extent(renderer) for t in framed if " -> " in t.get_text()]
    boxes = [t.get_bbox_patch().get_window_extent(renderer) for t in framed if " -> " not in t.get_text()]
    assert len(labels) >= 11 and len(boxes) >= 6
    assert [(i, j) for i in range(len(labels)) for j in range(i) if _overlap(labels[i], labels[j]) > 0] == []
    assert [i for i, a in enumerate(labels) for b in boxes if _overlap(a, b) > 0] == []
