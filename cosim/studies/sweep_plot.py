"""Plots of a sweep summary: a metric against one parameter, or a heat map over two."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean


def _column(frame: Any, name: str, what: str) -> None:
    if name not in frame.columns:
        raise ConfigError(f"plot_sweep: no {what} column {name!r} in the summary{did_you_mean(name, frame.columns)}")


def plot_summary(summary: Any, metric: str, x: str, y: str | None = None, output: str | Path | None = None,
                 ax: Any = None):
    """Draw `metric` against `x` (mean of the runs sharing x, with their min-max band), or as a heat map
    over `x` and `y` (mean per cell). Failed runs are left out. Writes `output` (PNG) if given."""
    import matplotlib

    if output is not None and ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    if isinstance(summary, (str, Path)):
        summary = pd.read_csv(summary)
    for name, what in ((metric, "metric"), (x, "parameter")) + (((y, "parameter"),) if y else ()):
        _column(summary, name, what)
    ok = summary[summary["status"] == "ok"] if "status" in summary.columns else summary
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.4))
    if y is None:
        stats = ok.groupby(x)[metric].agg(["mean", "min", "max", "count"]).sort_index()
        ax.plot(stats.index, stats["mean"], "o-", label=metric)
        if (stats["count"] > 1).any():
            ax.fill_between(stats.index, stats["min"], stats["max"], alpha=0.25, label="min-max")
            ax.legend()
        ax.set_xlabel(x)
        ax.set_ylabel(metric)
        values = stats.index.to_numpy(dtype=float)
        if len(values) > 2 and values.min() > 0 and values.max() / values.min() > 50:
            ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
    else:
        table = ok.pivot_table(index=y, columns=x, values=metric, aggfunc="mean").sort_index().sort_index(axis=1)
        image = ax.imshow(table.to_numpy(dtype=float), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(table.shape[1]), [f"{v:.3g}" for v in table.columns], rotation=45)
        ax.set_yticks(range(table.shape[0]), [f"{v:.3g}" for v in table.index])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.figure.colorbar(image, ax=ax, label=metric)
        for i in range(table.shape[0]):
            for j in range(table.shape[1]):
                v = table.iat[i, j]
                if v == v:
                    bright = image.norm(v) > 0.6
                    ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=7, color="k" if bright else "w")
    ax.set_title(f"{metric}" + (f" over {x} and {y}" if y else f" against {x}"))
    if output is not None:
        Path(output).parent.mkdir(parents=True, exist_ok=True)
        ax.figure.tight_layout()
        ax.figure.savefig(output, dpi=120)
        plt.close(ax.figure)
    return ax
