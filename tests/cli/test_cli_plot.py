"""`cosim plot` through the real command: exact column names with brackets, image formats, units, --overlay."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cosim.core.errors import ConfigError
from cosim.studies.plots import _axis_label, image_formats, scenario_units, select_columns
from paths import TESTS

COSIM = str(Path(sys.executable).parent / "cosim")

SCENARIO = f"""
connections = ["src.y -> lag.u"]

[experiment]
stop = 0.1
step = 0.01

[components.src]
class = "{TESTS / 'pycomps.py'}:Constant"

[components.lag]
class = "{TESTS / 'pycomps.py'}:ExactLag"
"""


def cosim(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([COSIM, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)


@pytest.fixture
def csv(tmp_path: Path) -> Path:
    path = tmp_path / "out.csv"
    path.write_text("time,m.y[0],m.y[1],src.y,lag.y\n0,1,2,3,4\n0.1,2,3,4,5\n")
    return path


def test_exact_names_before_patterns():
    cols = ["m.y[0]", "m.y[1]", "m.z"]
    assert select_columns(cols, ["m.y[0]"]) == ["m.y[0]"]
    assert select_columns(cols, ["m.y*"]) == ["m.y[0]", "m.y[1]"]
    assert select_columns(["m.y0", "m.y1"], ["m.y[01]"]) == ["m.y0", "m.y1"]   # still a glob when no exact column
    with pytest.raises(ConfigError, match=r"did you mean 'm\.y\[0\]'"):
        select_columns(cols, ["m.y[0"])


def test_plot_a_bracketed_column_and_any_format(csv, tmp_path):
    p = cosim("plot", csv, "m.y[0]", "-o", "a.svg", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "a.svg").read_text().lstrip().startswith("<?xml")
    p = cosim("plot", csv, "m.y[1]", "-o", "a.pdf", cwd=tmp_path)
    assert p.returncode == 0 and (tmp_path / "a.pdf").read_bytes()[:4] == b"%PDF"


def test_unknown_format_lists_what_matplotlib_writes(csv, tmp_path):
    p = cosim("plot", csv, "-o", "x.foo", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert "-o x.foo: unknown image format '.foo'" in p.stderr and ".png" in p.stderr and ".svg" in p.stderr
    assert not (tmp_path / "x.foo").exists()
    assert {"png", "svg", "pdf"} <= set(image_formats())


def test_units_from_the_scenario_and_overlay(csv, tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO)
    units = scenario_units(scenario)
    assert units["src.y"] == "V" and units["lag.y"] == "V" and units["lag.T"] == "s"
    assert _axis_label(["src.y", "lag.y"], units) == "[V]"
    assert _axis_label(["src.y", "lag.T"], units) == "[V, s]"
    assert _axis_label(["m.y[0]"], units) == ""
    p = cosim("plot", csv, "src.y", "lag.y", "--scenario", scenario, "--overlay", "-o", "o.png", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_overlay_draws_one_axis_with_units_in_the_legend(csv, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from cosim.studies.plots import plot_csv

    drawn = []
    monkeypatch.setattr(Figure, "savefig", lambda fig, *a, **k: drawn.append(fig))
    units = {"src.y": "V", "lag.y": "V"}
    plot_csv(csv, ["src.y", "lag.y"], tmp_path / "o.png", units=units, overlay=True)
    plot_csv(csv, ["src.y", "m.y[0]"], tmp_path / "p.png", units=units)
    overlay, panels = drawn
    (ax,) = overlay.get_axes()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["src.y [V]", "lag.y [V]"]
    assert ax.get_ylabel() == "[V]" and len(ax.get_lines()) == 2
    assert [a.get_ylabel() for a in panels.get_axes()] == ["src.y\n[V]", "m.y[0]"]


def test_integer_boolean_and_discrete_signals_are_drawn_as_steps(build_test_fmu, tmp_path, monkeypatch):
    """A counter's Integer and Boolean outputs hold between steps: `cosim plot` and `cosim run --plot` draw them as
    steps (a value holds from its row to the next); a Real drawn as a line."""
    import matplotlib.pyplot as plt

    from cosim.cli import main

    figures = []
    monkeypatch.setattr(plt, "close", figures.append)
    fmu = build_test_fmu("counter", "2.0")
    csv = tmp_path / "c.csv"
    assert main(["run", str(fmu), "-o", str(csv), "--quiet", "--plot"]) == 0
    assert main(["plot", str(csv), "-o", str(tmp_path / "again.png")]) == 0
    lag = tmp_path / "lag.csv"
    lag.write_text("time,m.y\n0,0.0\n0.5,0.25\n1,0.5\n")
    assert main(["plot", str(lag), "-o", str(tmp_path / "lag.png")]) == 0
    styles = [[(ax.get_ylabel().split("\n")[0], line.get_drawstyle()) for ax in fig.axes for line in ax.get_lines()]
              for fig in figures]
    assert styles[:2] == [[("counter.count", "steps-post"), ("counter.even", "steps-post")]] * 2
    assert styles[2] == [("m.y", "default")]


def test_sweep_plots_label_their_axes_with_units(tmp_path):
    """plot_sweep takes the parameters' units from the sweep's scenario, and any name's from a mapping."""
    import pandas as pd
    from paths import ROOT

    from cosim.studies.sweep import plot_sweep

    summary = pd.DataFrame({"case": range(4), "status": ["ok"] * 4, "controller.c": [1e3, 1e3, 4e3, 4e3],
                            "controller.K": [2e6, 5e6, 2e6, 5e6], "e_rms": [3.0, 2.0, 1.5, 1.0]})
    scenario = ROOT / "scenarios" / "paper_smc_2hz.toml"
    ax = plot_sweep(summary, "e_rms", "controller.c", output=tmp_path / "line.png", units=scenario)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("controller.c [1/s]", "e_rms")
    ax = plot_sweep(summary, "e_rms", "controller.c", "controller.K", output=tmp_path / "heat.png",
                    units={"controller.c": "1/s", "controller.K": "N/s2", "e_rms": "N"})
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("controller.c [1/s]", "controller.K [N/s2]")
    assert ax.figure.axes[-1].get_ylabel() == "e_rms [N]"        # the colour bar
