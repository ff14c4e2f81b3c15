"""Plots of result CSVs (chosen signals against time, one panel per signal or all on one axis) and of sweep
summaries (a metric against a parameter, or a heat map over two).

A CSV holds no units; `units` (from `scenario_units`, the components of the scenario that wrote the CSV) labels
the axes with them.
"""
from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean


def select_columns(columns: Sequence[str], patterns: Sequence[str], where: str = "") -> list[str]:
    """Columns matching each pattern, in pattern order: an exact name first (so 'm.y[0]' is that column), else a
    shell wildcard ('plant.*', 'm.y[01]')."""
    chosen: list[str] = []
    for pat in patterns:
        hits = [pat] if pat in columns else [c for c in columns if fnmatchcase(c, pat)]
        if not hits:
            raise ConfigError(f"{where}no column matches {pat!r}{did_you_mean(pat, columns)}")
        chosen += [h for h in hits if h not in chosen]
    return chosen


def image_formats() -> list[str]:
    """The file suffixes (without the dot) matplotlib can write."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def check_image_path(output: Path) -> None:
    """Refuse, before drawing, a file name whose suffix matplotlib cannot write."""
    suffix = output.suffix.lower().removeprefix(".")
    formats = image_formats()
    if suffix not in formats:
        what = f"unknown image format '.{suffix}'" if suffix else "no suffix to pick the image format"
        raise ConfigError(f"-o {output}: {what}; use one of {', '.join('.' + f for f in formats)}")


def scenario_units(scenario: Path) -> dict[str, str]:
    """'component.variable' -> unit of every variable with a unit in the scenario's components (built, not run)."""
    return scenario_signals(scenario)[0]


def scenario_signals(scenario: Path) -> tuple[dict[str, str], set[str]]:
    """The units and the piecewise-constant signals (signal_kinds) of the scenario's components (built, not run)."""
    from cosim.formats.load import load_scenario

    system = load_scenario(scenario).build()
    try:
        return signal_kinds(system.components)
    finally:
        for comp in system.components:
            comp.free()


def signal_kinds(components: Sequence[Any]) -> tuple[dict[str, str], set[str]]:
    """'component.variable' -> unit, and the signals that hold between changes (Integer, Boolean, enumerations and
    discrete Reals): drawn as steps, not as lines between samples."""
    units: dict[str, str] = {}
    steps: set[str] = set()
    for comp in components:
        for name, var in comp.variables.items():
            key = f"{comp.name}.{name}"
            if var.unit:
                units[key] = var.unit
            if var.kind != "float" or var.variability == "discrete":
                steps.add(key)
    return units, steps


def _axis_label(names: Sequence[str], units: Mapping[str, str]) -> str:
    found = sorted({units[n] for n in names if n in units})
    return f"[{', '.join(found)}]" if found else ""


def _read_result(csv: Path) -> Any:
    """A cosim CSV as a DataFrame, or a ConfigError saying why it is not one."""
    import pandas as pd

    if not csv.exists():
        raise ConfigError(f"file not found: {str(csv)!r}")
    try:
        df = pd.read_csv(csv)
    except Exception as exc:
        raise ConfigError(f"{csv}: cannot read as CSV ({exc})") from None
    if "time" not in df.columns:
        raise ConfigError(f"{csv}: no 'time' column; is this a cosim result?")
    return df


def plot_csv(csv: Path, signals: Sequence[str] = (), output: Path | None = None,
             units: Mapping[str, str] | None = None, overlay: bool = False,
             steps: Collection[str] | None = None) -> Path:
    """Draw `signals` (default: every column) of a cosim CSV against time into an image (format by suffix).

    `units` maps column names to units for the axis labels; `overlay` draws every signal on one axis. `steps` are
    the columns drawn as steps (a value holds from its row to the next, as a zero-order hold); None: the columns
    of whole numbers only (Integer and Boolean outputs; a CSV holds no variability).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    df = _read_result(csv)
    names = [c for c in df.columns if c != "time"]
    chosen = select_columns(names, signals, f"{csv}: ") if signals else names
    if not chosen:
        raise ConfigError(f"{csv}: nothing to plot")
    output = output or csv.with_suffix(".png")
    check_image_path(output)
    units = units or {}
    if steps is None:
        steps = {c for c in chosen if pd.api.types.is_integer_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c])}

    def line(ax: Any, name: str, **style: Any) -> None:
        if name in steps:
            ax.step(df["time"], df[name], where="post", lw=1.0, **style)
        else:
            ax.plot(df["time"], df[name], lw=1.0, **style)
    if overlay:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        for name in chosen:
            unit = f" [{units[name]}]" if name in units else ""
            line(ax, name, label=name + unit)
        ax.set_ylabel(_axis_label(chosen, units))
        ax.legend(fontsize=8, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=min(len(chosen), 3),
                  frameon=False)                     # above the axis: never over a curve
        ax.grid(True, alpha=0.3)
        axes = [[ax]]
    else:
        fig, axes = plt.subplots(len(chosen), 1, sharex=True, figsize=(9, 1.2 + 1.8 * len(chosen)), squeeze=False)
        for ax, name in zip(axes[:, 0], chosen):
            line(ax, name)
            label = name + (f"\n[{units[name]}]" if name in units else "")
            ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=8)
            ax.grid(True, alpha=0.3)
    axes[-1][0].set_xlabel("time [s]")
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output


# sweep summaries ------------------------------------------------------------------------------------------
def _column(frame: Any, name: str, what: str) -> None:
    if name not in frame.columns:
        raise ConfigError(f"plot_sweep: no {what} column {name!r} in the summary{did_you_mean(name, frame.columns)}")


def plot_summary(summary: Any, metric: str, x: str, y: str | None = None, output: str | Path | None = None,
                 ax: Any = None, units: Mapping[str, str] | str | Path | None = None):
    """Draw `metric` against `x` (mean of the runs sharing x, with their min-max band), or as a heat map
    over `x` and `y` (mean per cell). Failed runs are left out. Writes `output` (PNG) if given.

    `units` labels the axes: a mapping of parameter and metric names to units ({"e_rms": "N"}), or the sweep's
    scenario file, whose components give the parameters' units."""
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
    units = scenario_units(Path(units)) if isinstance(units, (str, Path)) else dict(units or {})

    def label(name: str) -> str:
        return f"{name} [{units[name]}]" if units.get(name) else name
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.4))
    if y is None:
        stats = ok.groupby(x)[metric].agg(["mean", "min", "max", "count"]).sort_index()
        ax.plot(stats.index, stats["mean"], "o-", label=label(metric))
        if (stats["count"] > 1).any():
            ax.fill_between(stats.index, stats["min"], stats["max"], alpha=0.25, label="min-max")
            ax.legend()
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(metric))
        values = stats.index.to_numpy(dtype=float)
        if len(values) > 2 and values.min() > 0 and values.max() / values.min() > 50:
            ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
    else:
        table = ok.pivot_table(index=y, columns=x, values=metric, aggfunc="mean").sort_index().sort_index(axis=1)
        image = ax.imshow(table.to_numpy(dtype=float), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(table.shape[1]), [f"{v:.3g}" for v in table.columns], rotation=45)
        ax.set_yticks(range(table.shape[0]), [f"{v:.3g}" for v in table.index])
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(y))
        ax.figure.colorbar(image, ax=ax, label=label(metric))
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
