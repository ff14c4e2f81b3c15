"""The report's figures: every title unique, the adaptive gain with its unit, legends clear of the curves."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from exo.report import make_report  # noqa: E402
from app.test_report import _spec  # noqa: E402


def test_figure_titles_unique_units_and_legends_outside(tmp_path, monkeypatch):
    spec = _spec(tmp_path)
    spec.write_text(spec.read_text().replace("figures = false", "figures = true")    # both comparisons draw
                    .replace("workers = 2", "workers = 1"))        # in this process, where savefig is captured
    seen: list[dict] = []
    save = Figure.savefig

    def capture(fig, fname, *args, **kwargs):
        fig.canvas.draw()
        axes = fig.get_axes()
        seen.append({
            "name": Path(fname).name,
            "title": (fig._suptitle.get_text() if fig._suptitle else "") + " | "
                     + " ".join(a.get_title() for a in axes),
            "ylabels": [a.get_ylabel() for a in axes],
            "legends_outside": all(a.get_legend().get_window_extent().y0 >= a.get_window_extent().y1 - 1.0
                                   for a in axes if a.get_legend() is not None),
        })
        return save(fig, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", capture)
    make_report(spec, tmp_path / "out")
    gains = [f for f in seen if f["name"].endswith("_gain.png")]
    assert len(gains) == 2                                    # the operating point and the tuned comparison
    titles = [f["title"] for f in seen]
    assert len(set(titles)) == len(titles), titles
    for f in gains:
        assert f["ylabels"] == ["controller.K [N/s2]"]
    assert all(f["legends_outside"] for f in seen)
