"""Comparison reports: run a set of scenarios for two or more controllers and tabulate and plot the errors.

Everything specific to an application is in the spec file (TOML, see scenarios/paper_report.toml); this module only
knows the vocabulary of the spec:

* ``stop``, ``window = [t0, t1]`` (the steady-state window), ``workers``, ``[quick]`` (stop, window, grid_points:
  the first and last value of each grid axis, cases: the names kept, variations: how many robustness variations);
* ``[controllers.KEY]`` with ``label`` and optionally ``gain`` (a signal plotted over time); the first controller
  is the baseline the others' reductions are computed against;
* ``[errors.KEY]``: ``signal - minus``, each a recorded "component.variable" column;
* ``[[cases]]``: ``name``, ``label``, ``scenarios = {controller: path}``, ``errors`` (keys), ``paper`` (the published
  values per error: one number per controller and/or ``reduction`` in percent), ``zoom``, ``figures``, ``tune``
  (false: the tuned comparison runs the case with its scenarios' own settings, no grid);
* ``[[comparisons]]``: ``name``, ``label``, ``overrides.<controller> = {...}``, or ``tune = true`` with ``metric``
  ("rms" or "max") to pick, per case and controller, the best point of ``[grids.<controller>]``;
* ``[robustness]``: ``settings`` (comparison name(s)), ``cases``, ``variations = [{label, scale = {...}}]``, each
  scale multiplying the value the scenario gives a parameter.

Tuning grids run as sweeps (cosim.sweep: reused instances, worker processes). The comparison and robustness runs,
whose whole recordings the figures need, go through the engine (cosim.scenario.load_scenario,
cosim.execution.run_scenario) in parallel processes.
Outputs in ``out_dir``: ``report.md``, ``comparison.csv``, ``tuning.csv``, ``robustness.csv``, PNG figures and
``runs/*.csv`` (every comparison and robustness run; grid runs are summarised in ``tuning.csv`` only).
"""
from __future__ import annotations

import itertools
import math
import os
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, CosimError


# ------------------------------------------------------------------------------------------------
@dataclass
class Job:
    key: tuple
    scenario: Path
    overrides: dict[str, Any]
    stop: float
    keep: bool = True                  # return the DataFrame


@dataclass
class Outcome:
    key: tuple
    metrics: dict[str, tuple[float, float]] = field(default_factory=dict)   # error -> (max, rms)
    frame: Any = None
    error: str | None = None


def _metrics(df, errors: dict[str, dict], window: tuple[float, float]) -> dict[str, tuple[float, float]]:
    t = df["time"].to_numpy()
    mask = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    out = {}
    for key, err in errors.items():
        if err["signal"] not in df or err["minus"] not in df:
            continue
        e = (df[err["signal"]].to_numpy() - df[err["minus"]].to_numpy())[mask]
        out[key] = (float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e)))) if e.size else (math.nan, math.nan)
    return out


def _execute(args: tuple[Job, dict, tuple[float, float]]) -> Outcome:
    job, errors, window = args
    from .execution import run_scenario
    from .scenario import load_scenario

    try:
        sc = load_scenario(job.scenario, overrides=dict(job.overrides), stop_time=job.stop)
        df = run_scenario(sc, csv=False, progress=False)
    except CosimError as exc:
        return Outcome(job.key, {k: (math.inf, math.inf) for k in errors}, None, str(exc))
    m = _metrics(df, errors, window)
    return Outcome(job.key, m, df if job.keep else None)


def _run_all(jobs: list[Job], errors: dict, window: tuple[float, float], workers: int) -> dict[tuple, Outcome]:
    args = [(j, errors, window) for j in jobs]
    if workers <= 1 or len(jobs) <= 1:
        return {o.key: o for o in map(_execute, args)}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return {o.key: o for o in pool.map(_execute, args, chunksize=max(1, len(args) // (8 * workers)))}


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    if isinstance(x, float) and math.isinf(x):
        return "diverged"
    return f"{x:.{digits}g}"


def _reduction(base: float, other: float) -> float:
    if not (math.isfinite(base) and math.isfinite(other)) or base == 0.0:
        return math.nan
    return 100.0 * (1.0 - other / base)


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


# ------------------------------------------------------------------------------------------------
class _Spec:
    """The spec file, checked, with paths resolved and the quick settings applied."""

    def __init__(self, path: Path, quick: bool) -> None:
        try:
            with open(path, "rb") as f:
                d = tomllib.load(f)
        except FileNotFoundError:
            raise ConfigError(f"report spec not found: {str(path)!r}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: TOML syntax error: {exc}") from None
        self.path = path
        self.base = path.parent
        self.raw = d
        self.title = d.get("title", "Report")
        self.notes = d.get("notes", "").strip()
        self.stop = float(d.get("stop", 1.0))
        self.window = tuple(float(x) for x in d.get("window", [0.0, self.stop]))
        self.workers = int(d.get("workers", 2))
        self.grid_points = None
        if quick:
            q = d.get("quick", {})
            self.stop = float(q.get("stop", self.stop))
            self.window = tuple(float(x) for x in q.get("window", self.window))
            self.grid_points = int(q.get("grid_points", 2))
            if "cases" in q:
                keep = set(q["cases"])
                d["cases"] = [c for c in d.get("cases", []) if c.get("name") in keep]
                rob = dict(d.get("robustness", {}))
                rob["cases"] = [c for c in rob.get("cases", []) if c in keep]
                d["robustness"] = rob
            if "variations" in q and "robustness" in d:
                rob = dict(d["robustness"])
                rob["variations"] = list(rob.get("variations", []))[: int(q["variations"])]
                d["robustness"] = rob
        self.workers = max(1, min(self.workers, os.cpu_count() or 1))
        self.controllers: dict[str, dict] = d.get("controllers") or {}
        if len(self.controllers) < 1:
            raise ConfigError(f"{path}: needs [controllers.KEY] tables")
        self.errors: dict[str, dict] = d.get("errors") or {}
        for k, e in self.errors.items():
            if "signal" not in e or "minus" not in e:
                raise ConfigError(f"{path}: [errors.{k}] needs 'signal' and 'minus'")
        self.signals: dict[str, Any] = d.get("signals", {})
        self.cases: list[dict] = d.get("cases", [])
        for c in self.cases:
            for k in ("name", "scenarios"):
                if k not in c:
                    raise ConfigError(f"{path}: every [[cases]] needs {k!r}")
            for ctrl, scen in c["scenarios"].items():
                if ctrl not in self.controllers:
                    raise ConfigError(f"{path}: case {c['name']!r}: unknown controller {ctrl!r}")
                p = self.base / scen
                if not p.exists():
                    raise ConfigError(f"{path}: case {c['name']!r}: scenario {str(p)!r} not found")
            for e in c.get("errors", []):
                if e not in self.errors:
                    raise ConfigError(f"{path}: case {c['name']!r}: unknown error {e!r}")
        self.case_by_name = {c["name"]: c for c in self.cases}
        self.comparisons: list[dict] = d.get("comparisons", [])
        self.grids: dict[str, dict[str, list]] = d.get("grids", {})
        if self.grid_points is not None:
            self.grids = {ctrl: {k: (v if len(v) <= self.grid_points else
                                     [v[0], v[-1]] if self.grid_points == 2 else v[:self.grid_points])
                                 for k, v in g.items()} for ctrl, g in self.grids.items()}
        self.robustness: dict = d.get("robustness", {})

    def scenario(self, case: dict, ctrl: str) -> Path:
        return (self.base / case["scenarios"][ctrl]).resolve()

    def grid(self, ctrl: str) -> list[dict[str, Any]]:
        g = self.grids.get(ctrl, {})
        if not g:
            return [{}]
        keys = list(g)
        return [dict(zip(keys, vals)) for vals in itertools.product(*(g[k] for k in keys))]


def _plain(value: Any) -> Any:
    """numpy scalars from a DataFrame row -> Python numbers, for overrides and the tuning table."""
    return value.item() if hasattr(value, "item") else value


def _tune(S: "_Spec", case: dict, ctrl: str, errors: list[str]):
    """The grid of one controller on one case, run as a cosim sweep (reused instances, worker processes)."""
    from .sweep import Sweep, run_sweep

    grid = S.grids.get(ctrl, {})
    metrics = {}
    for e in errors:
        diff = f"col({S.errors[e]['signal']!r}) - col({S.errors[e]['minus']!r})"
        metrics[f"{e}_max"] = f"max(abs({diff}))"
        metrics[f"{e}_rms"] = f"rms({diff})"
    sweep = Sweep(S.scenario(case, ctrl), grid={k: list(v) for k, v in grid.items()}, metrics=metrics,
                  window=S.window, stop_time=S.stop, where=f"{S.path}: tuning {case['name']}/{ctrl}")
    return run_sweep(sweep, workers=S.workers if len(S.grid(ctrl)) > 1 else 1)


# ------------------------------------------------------------------------------------------------
def make_report(spec: Path, out_dir: Path, quick: bool = False) -> Path:
    """Run everything the spec asks for and write the report; returns the path of the Markdown file."""
    spec = Path(spec)
    out_dir = Path(out_dir)
    S = _Spec(spec, quick)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "runs").mkdir(exist_ok=True)
    ctrls = list(S.controllers)
    base_ctrl = ctrls[0]
    _prebuild(S)

    # 1. tuning grids ----------------------------------------------------------------------------------
    tuned: dict[tuple[str, str], dict[str, Any]] = {}
    tuning_rows: list[list[Any]] = []
    tune_comp = next((c for c in S.comparisons if c.get("tune")), None)
    if tune_comp is not None:
        metric = tune_comp.get("metric", "rms")
        tuned_cases = [c for c in S.cases if c.get("tune", True)]
        for case in tuned_cases:
            errs = case.get("errors", list(S.errors))
            for ctrl in ctrls:
                if ctrl not in case["scenarios"]:
                    continue
                summary = _tune(S, case, ctrl, errs)
                best, best_val = None, math.inf
                for _, row in summary.iterrows():
                    point = {k: _plain(row[k]) for k in S.grids.get(ctrl, {})}
                    failed = row["status"] != "ok"
                    vals = {e: (math.inf, math.inf) if failed else (float(row[f"{e}_max"]), float(row[f"{e}_rms"]))
                            for e in errs}
                    val = vals[errs[0]][1 if metric == "rms" else 0]
                    tuning_rows.append([case["name"], ctrl, *[f"{k}={v!r}" for k, v in point.items()],
                                        *[x for e in errs for x in vals[e]], row["error"] if failed else ""])
                    if val < best_val:
                        best, best_val = point, val
                tuned[(case["name"], ctrl)] = best if best is not None else {}

    def overrides_for(comp: dict, case: dict, ctrl: str) -> dict[str, Any]:
        if comp.get("tune"):
            return dict(tuned.get((case["name"], ctrl), {}))
        return dict(comp.get("overrides", {}).get(ctrl, {}))

    # 2. comparisons and robustness -------------------------------------------------------------------------
    jobs = []
    for comp in S.comparisons:
        for case in S.cases:
            for ctrl in ctrls:
                if ctrl in case["scenarios"]:
                    jobs.append(Job(("cmp", comp["name"], case["name"], ctrl), S.scenario(case, ctrl),
                                    overrides_for(comp, case, ctrl), S.stop))
    rob = S.robustness
    rob_settings = rob.get("settings", [])
    rob_settings = [rob_settings] if isinstance(rob_settings, str) else list(rob_settings)
    comp_by_name = {c["name"]: c for c in S.comparisons}
    for sname in rob_settings:
        if sname not in comp_by_name:
            raise ConfigError(f"{spec}: [robustness] settings: unknown comparison {sname!r}")
    for sname in rob_settings:
        for cname in rob.get("cases", []):
            case = S.case_by_name.get(cname)
            if case is None:
                raise ConfigError(f"{spec}: [robustness] cases: unknown case {cname!r}")
            for vi, var in enumerate(rob.get("variations", [])):
                for ctrl in ctrls:
                    if ctrl not in case["scenarios"]:
                        continue
                    ov = overrides_for(comp_by_name[sname], case, ctrl)
                    ov.update(_scaled(S.scenario(case, ctrl), var.get("scale", {}), spec))
                    jobs.append(Job(("rob", sname, cname, vi, ctrl), S.scenario(case, ctrl), ov, S.stop))
    results = _run_all(jobs, S.errors, S.window, S.workers)

    # 3. write ------------------------------------------------------------------------------------------
    for key, o in results.items():
        if o.frame is not None:
            o.frame.to_csv(out_dir / "runs" / ("_".join(str(k) for k in key[1:]) + ".csv"), index=False)

    md: list[str] = [f"# {S.title}", ""]
    if S.notes:
        md += [S.notes, ""]
    md += [f"Runs of {S.stop:g} s; steady-state window {S.window[0]:g} .. {S.window[1]:g} s."
           + (" **Quick mode** (short runs, reduced grids): not for conclusions." if quick else ""), ""]

    md += _system_figure(S.scenario(S.cases[0], base_ctrl), out_dir)

    cmp_header = ["comparison", "case", "error"]
    for ctrl in ctrls:
        lab = S.controllers[ctrl].get("label", ctrl)
        cmp_header += [f"{lab} max", f"{lab} RMS"]
    for ctrl in ctrls[1:]:
        lab = S.controllers[ctrl].get("label", ctrl)
        cmp_header += [f"{lab} reduction of max %", f"{lab} reduction of RMS %"]
    for ctrl in ctrls:
        cmp_header += [f"paper {S.controllers[ctrl].get('label', ctrl)}"]
    cmp_header += ["paper reduction %"]
    csv_rows: list[list[Any]] = []
    for comp in S.comparisons:
        md += [f"## {comp.get('label', comp['name'])}", ""]
        rows = []
        for case in S.cases:
            for ekey in case.get("errors", list(S.errors)):
                vals: list[Any] = []
                per = {}
                for ctrl in ctrls:
                    o = results.get(("cmp", comp["name"], case["name"], ctrl))
                    m = o.metrics.get(ekey, (math.nan, math.nan)) if o else (math.nan, math.nan)
                    per[ctrl] = m
                    vals += list(m)
                for ctrl in ctrls[1:]:
                    vals += [_reduction(per[base_ctrl][0], per[ctrl][0]), _reduction(per[base_ctrl][1], per[ctrl][1])]
                paper = case.get("paper", {}).get(ekey, {})
                vals += [paper.get(ctrl) for ctrl in ctrls] + [paper.get("reduction")]
                row = [comp["name"], case.get("label", case["name"]), S.errors[ekey].get("label", ekey)] + vals
                csv_rows.append(row)
                rows.append([case.get("label", case["name"]), S.errors[ekey].get("label", ekey)]
                            + [_fmt(v) if not isinstance(v, str) else v for v in vals])
        md += [_md_table(cmp_header[1:], rows), ""]
        failed = [(k, o.error) for k, o in results.items() if k[0] == "cmp" and k[1] == comp["name"] and o.error]
        for k, err in failed:
            md += [f"* run {k[2]} / {k[3]} failed: {err}"]
        if comp.get("tune"):
            md += ["Tuned parameters (best steady-state "
                   f"{comp.get('metric', 'rms').upper()} of the case's first error):", ""]
            trows = [[case.get("label", case["name"]), S.controllers[ctrl].get("label", ctrl),
                      ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                                for k, v in tuned.get((case["name"], ctrl), {}).items())]
                     for case in S.cases if case.get("tune", True) for ctrl in ctrls if ctrl in case["scenarios"]]
            md += [_md_table(["case", "controller", "parameters"], trows), ""]
            grid_desc = "; ".join(f"{S.controllers[c].get('label', c)}: " + ", ".join(
                f"{k} in {v}" for k, v in S.grids.get(c, {}).items()) for c in ctrls)
            md += [f"Grids: {grid_desc}. All points: tuning.csv.", ""]
        md += _figures(S, comp, results, ctrls, out_dir)
    _write_csv(out_dir / "comparison.csv", cmp_header, csv_rows)
    _write_csv(out_dir / "tuning.csv", ["case", "controller", "point...", "metrics (max, rms per error)...", "error"],
               tuning_rows)

    if rob_settings:
        md += ["## Robustness: plant off from the model the observer and controller assume", ""]
        rheader = ["settings", "case", "variation", "error"]
        for ctrl in ctrls:
            lab = S.controllers[ctrl].get("label", ctrl)
            rheader += [f"{lab} max", f"{lab} RMS"]
        for ctrl in ctrls[1:]:
            rheader += [f"{S.controllers[ctrl].get('label', ctrl)} reduction of RMS %"]
        rrows = []
        for sname in rob_settings:
            for cname in rob.get("cases", []):
                case = S.case_by_name[cname]
                ekey = case.get("errors", list(S.errors))[0]
                for vi, var in enumerate(rob.get("variations", [])):
                    vals, per = [], {}
                    for ctrl in ctrls:
                        o = results.get(("rob", sname, cname, vi, ctrl))
                        m = o.metrics.get(ekey, (math.nan, math.nan)) if o else (math.nan, math.nan)
                        per[ctrl] = m
                        vals += list(m)
                    vals += [_reduction(per[base_ctrl][1], per[c][1]) for c in ctrls[1:]]
                    rrows.append([sname, case.get("label", cname), var.get("label", str(vi)),
                                  S.errors[ekey].get("label", ekey)] + vals)
        _write_csv(out_dir / "robustness.csv", rheader, rrows)
        md += [_md_table(rheader, [[r[0], r[1], r[2], r[3]] + [_fmt(v) for v in r[4:]] for r in rrows]), ""]
    md += ["Files: comparison.csv, tuning.csv, robustness.csv, runs/*.csv (one per comparison/robustness run).", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md))
    return path


def _system_figure(scenario: Path, out_dir: Path) -> list[str]:
    """The loop's picture (cosim graph) for the report's first scenario."""
    from .system_picture import scenario_picture

    target = scenario_picture(scenario, out_dir / "system.png")
    return ["## The loop", "", f"![The loop of {scenario.name}: boxes numbered in stepping order, the loop in colour]"
            f"({target.name})", "", f"The system of `{scenario.name}` (`cosim graph`; DOT text: `-o system.dot`).", ""]


def _prebuild(S: _Spec) -> None:
    """Load (and so build) every scenario once in this process, so that workers find the built FMUs cached."""
    from .scenario import load_scenario

    for case in S.cases:
        for ctrl in case["scenarios"]:
            sc = load_scenario(S.scenario(case, ctrl))
            for comp in sc.components.values():
                if comp.fmu is not None:
                    comp.resolve_fmu()


def _scaled(scenario: Path, scale: dict[str, float], spec: Path) -> dict[str, float]:
    """{"comp.var": factor} -> {"comp.var": factor * value the scenario gives}."""
    if not scale:
        return {}
    from .scenario import load_scenario

    sc = load_scenario(scenario)
    out = {}
    for key, factor in scale.items():
        comp, _, var = key.partition(".")
        spec_c = sc.components.get(comp)
        if spec_c is None or var not in spec_c.parameters:
            raise ConfigError(f"{spec}: [robustness] scale {key!r}: {scenario.name} does not give {key} a value "
                              "(set it in the component config so that it can be scaled)")
        out[key] = float(spec_c.parameters[var]) * float(factor)
    return out


def _figures(S: _Spec, comp: dict, results: dict, ctrls: list[str], out_dir: Path) -> list[str]:
    """Figs 5/6 layout per case and controller: overall, zoom, error, control; plus adaptive gains."""
    if comp.get("figures", True) is False:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sig = S.signals
    ref, act, ctl = sig.get("reference"), sig.get("actual"), sig.get("control")
    scale = float(sig.get("control_scale", 1.0))
    fu, cu = sig.get("force_unit", ""), sig.get("control_unit", "")
    md: list[str] = []
    for case in S.cases:
        if not case.get("figures", False):
            continue
        for ctrl in ctrls:
            o = results.get(("cmp", comp["name"], case["name"], ctrl))
            if o is None or o.frame is None:
                continue
            df = o.frame
            t = df["time"].to_numpy()
            lab = S.controllers[ctrl].get("label", ctrl)
            fig, ax = plt.subplots(4, 1, figsize=(8, 10))
            if ref in df and act in df:
                ax[0].plot(t, df[ref], "k--", lw=1, label="desired")
                ax[0].plot(t, df[act], "b", lw=0.8, label="actual")
                ax[0].set_ylabel(f"force [{fu}]")
                ax[0].legend(loc="upper right")
                z0, z1 = case.get("zoom", [S.window[0], min(S.window[1], S.window[0] + 0.2)])
                m = (t >= z0) & (t <= z1)
                if not m.any():                                  # zoom outside a shortened (quick) run
                    z0, z1 = S.window[1] - 0.2 * (S.window[1] - S.window[0]), S.window[1]
                    m = (t >= z0) & (t <= z1)
                ax[1].plot(t[m], df[ref][m], "k--", lw=1)
                ax[1].plot(t[m], df[act][m], "b", lw=0.8)
                ax[1].set_ylabel(f"zoom [{fu}]")
                ax[0].axvspan(z0, z1, color="0.85")
            for ekey in case.get("errors", []):
                e = S.errors[ekey]
                if e["signal"] in df and e["minus"] in df:
                    ax[2].plot(t, df[e["signal"]] - df[e["minus"]], lw=0.7, label=e.get("label", ekey))
            ax[2].axvspan(*S.window, color="0.93")
            tw = (t >= S.window[0]) & (t <= S.window[1])
            peak = max((float(np.max(np.abs(df[S.errors[k]["signal"]][tw] - df[S.errors[k]["minus"]][tw])))
                        for k in case.get("errors", []) if S.errors[k]["signal"] in df and tw.any()), default=0.0)
            if peak > 0.0 and math.isfinite(peak):
                ax[2].set_ylim(-1.5 * peak, 1.5 * peak)          # the steady state; the transient is clipped
            ax[2].set_ylabel(f"error [{fu}]")
            ax[2].legend(loc="upper right")
            if ctl in df:
                ax[3].plot(t, df[ctl] * scale, "r", lw=0.7)
                ax[3].set_ylabel(f"control [{cu}]")
            ax[3].set_xlabel("time [s]")
            for a, letter in zip(ax, "abcd"):
                a.grid(alpha=0.3)
                a.set_title(f"{letter})", loc="left", fontsize=9)
            fig.suptitle(f"{lab}, {case.get('label', case['name'])}\n{comp.get('label', comp['name'])}", fontsize=10)
            fig.tight_layout()
            name = f"fig_{comp['name']}_{case['name']}_{ctrl}.png"
            fig.savefig(out_dir / name, dpi=90)
            plt.close(fig)
            md.append(f"![{lab}, {case['name']}]({name})")
            gain = S.controllers[ctrl].get("gain")
            if gain and gain in df:
                fig, a = plt.subplots(figsize=(8, 3))
                a.plot(t, df[gain], lw=0.8)
                a.set_xlabel("time [s]")
                a.set_ylabel(gain)
                a.grid(alpha=0.3)
                a.set_title(f"{lab} adaptive gain, {case.get('label', case['name'])}", fontsize=10)
                fig.tight_layout()
                gname = f"fig_{comp['name']}_{case['name']}_{ctrl}_gain.png"
                fig.savefig(out_dir / gname, dpi=90)
                plt.close(fig)
                md.append(f"![{lab} gain, {case['name']}]({gname})")
    return md + [""] if md else []
