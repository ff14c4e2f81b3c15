"""The report's figures: the loop's picture and, per case and controller, force, zoom, error, control and gain."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from cosim.formats.diagram import scenario_picture
from cosim.studies.plots import scenario_units
from exo.report.spec import ReportSpec


def has_figures(comp: dict, case: dict) -> bool:
    """Whether the comparison draws the case's figures (a comparison's and a case's `figures`)."""
    return comp.get("figures", True) is not False and bool(case.get("figures", False))


def make_figures(S: ReportSpec, comp: dict, results: dict, ctrls: list[str]) -> list[str]:
    """The comparison's figure lines, per case and controller, from the runs that drew them (case_figures)."""
    md = [line for case in S.comparison_cases(comp) if has_figures(comp, case) for ctrl in ctrls
          for line in getattr(results.get(("cmp", comp["name"], case["name"], ctrl)), "figures", [])]
    return md + [""] if md else []


def case_figures(S: ReportSpec, comp: dict, case: dict, ctrl: str, out_dir: Path, df) -> list[str]:
    """Figs 5/6 layout of one run: overall, zoom, error, control; plus the adaptive gain. Drawn where the run ran
    (a worker process), so that the figures are drawn in parallel; returns the report's lines for them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sig = S.signals
    ref, ctl = sig.get("reference"), sig.get("control")
    scale = float(sig.get("control_scale", 1.0))
    fu, cu = sig.get("force_unit", ""), sig.get("control_unit", "")
    window = S.comparison_span(comp)[1]
    act = case.get("actual", sig.get("actual"))          # a case may plot another force (the delivered one)
    t = df["time"].to_numpy()
    lab = S.controllers[ctrl].get("label", ctrl)
    errs = [k for k in case.get("errors", []) if S.errors[k]["signal"] in df and S.errors[k]["minus"] in df]
    own = errs[:1] if len(errs) > 1 else []          # the first error (the delivered force) alone
    fig, ax = plt.subplots(4 + len(own), 1, figsize=(8, 10 + 2 * len(own)))
    if ref in df and act in df:
        _force_axes(S, case, ax, t, df, ref, act, fu)
    for a, keys in ([(ax[2], own)] if own else []) + [(ax[2 + len(own)], errs[len(own):])]:
        if keys:
            _error_axes(S, case, ctrl, a, t, df, keys, fu, window)
    if ctl in df:
        ax[-1].plot(t, df[ctl] * scale, "r", lw=0.7)
        ax[-1].set_ylabel(f"control [{cu}]")
    ax[-1].set_xlabel("time [s]")
    for a, letter in zip(ax, "abcde"):
        a.grid(alpha=0.3)
        a.set_title(f"{letter})", loc="left", fontsize=9)
    fig.suptitle(f"{lab}, {case.get('label', case['name'])}\n{comp.get('label', comp['name'])}", fontsize=10)
    name = f"fig_{comp['name']}_{case['name']}_{ctrl}.png"
    save(fig, out_dir / name)
    return [f"![{lab}, {case['name']}]({name})", *_gain_figure(S, comp, case, ctrl, df, t, lab, out_dir)]


def save(fig: Any, path: Path) -> None:
    """Lay the figure out (tight), write it (90 dpi) and close it. fig.tight_layout() leaves a placeholder layout
    engine behind, and savefig draws a figure with an engine twice (a layout pass with rendering off, then the
    picture); without one it draws once: the same pixels for about 15 % less time per figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.set_layout_engine(None)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _force_axes(S: ReportSpec, case: dict, ax, t, df, ref: str, act: str, fu: str) -> None:
    """Panels a) and b): desired and actual force, overall and zoomed (the zoom marked in a)."""
    ax[0].plot(t, df[ref], "k--", lw=1, label="desired")
    ax[0].plot(t, df[act], "b", lw=0.8, label="actual")
    ax[0].set_ylabel(f"force [{fu}]")
    ax[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize=8, frameon=False)
    z0, z1 = case.get("zoom", [S.window[0], min(S.window[1], S.window[0] + 0.2)])
    m = (t >= z0) & (t <= z1)
    if not m.any():                                  # zoom outside a shortened (quick) run
        z0, z1 = S.window[1] - 0.2 * (S.window[1] - S.window[0]), S.window[1]
        m = (t >= z0) & (t <= z1)
    ax[1].plot(t[m], df[ref][m], "k--", lw=1)
    ax[1].plot(t[m], df[act][m], "b", lw=0.8)
    ax[1].set_ylabel(f"zoom [{fu}]")
    ax[0].axvspan(z0, z1, color="0.85")


def _error_axes(S: ReportSpec, case: dict, ctrl: str, a, t, df, keys: list[str], fu: str,
                window: tuple[float, float]) -> None:
    """An error panel: the errors `keys` (the first drawn on top), the y range set by their steady state, and the
    paper's band (+/- its steady-state amplitude for this controller) when the panel shows one error."""
    for z, k in enumerate(keys):
        e = S.errors[k]
        a.plot(t, df[e["signal"]] - df[e["minus"]], lw=0.7, label=e.get("label", k), zorder=3 + len(keys) - z)
    a.axvspan(*window, color="0.93")
    tw = (t >= window[0]) & (t <= window[1])
    peak = max((float(np.max(np.abs(df[S.errors[k]["signal"]][tw] - df[S.errors[k]["minus"]][tw])))
                for k in keys if tw.any()), default=0.0)
    paper = case.get("paper", {}).get(keys[0], {}).get(ctrl) if len(keys) == 1 else None
    if paper:
        a.axhspan(-paper, paper, color="tab:green", alpha=0.12, zorder=1, label=f"paper: ±{paper:g} {fu}")
        peak = max(peak, paper)
    if peak > 0.0 and math.isfinite(peak):
        a.set_ylim(-1.5 * peak, 1.5 * peak)          # the steady state; the transient is clipped
    a.set_ylabel(f"error [{fu}]")
    a.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize=8, frameon=False)


def _gain_figure(S: ReportSpec, comp: dict, case: dict, ctrl: str, df, t, lab: str, out_dir: Path) -> list[str]:
    """The adaptive gain over time, for a controller whose spec names a `gain` signal."""
    import matplotlib.pyplot as plt

    md: list[str] = []
    gain = S.controllers[ctrl].get("gain")
    if gain and gain in df:
        unit = scenario_units(S.scenario(case, ctrl)).get(gain)
        fig, a = plt.subplots(figsize=(8, 3))
        a.plot(t, df[gain], lw=0.8)
        a.set_xlabel("time [s]")
        a.set_ylabel(f"{gain} [{unit}]" if unit else gain)
        a.grid(alpha=0.3)
        a.set_title(f"{lab} adaptive gain, {case.get('label', case['name'])}\n"
                    f"{comp.get('label', comp['name'])}", fontsize=10)
        gname = f"fig_{comp['name']}_{case['name']}_{ctrl}_gain.png"
        save(fig, out_dir / gname)
        md.append(f"![{lab} gain, {case['name']}]({gname})")
    return md


def system_figure(scenario: Path, out_dir: Path) -> list[str]:
    """The loop's picture (cosim graph) for the report's first scenario."""
    target = scenario_picture(scenario, out_dir / "system.png")
    return ["## The loop", "", f"![The loop of {scenario.name}: boxes numbered in stepping order, the loop in colour]"
            f"({target.name})", "", f"The system of `{scenario.name}` (`cosim graph`; DOT text: `-o system.dot`).", ""]
