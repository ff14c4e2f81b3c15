"""The tuned comparison: one differential-evolution study per controller, judged on every case; its section."""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from cosim.formats.load import load_scenario
from cosim.studies.optimization import Study, Variant, optimize, variables_from_table
from cosim.studies.sweep import Sweep, run_sweep
from exo.report.figures import save
from exo.report.runs import scaled, invalidity
from exo.report.spec import ReportSpec
from exo.report.tables import effort_metrics, error_expr, fmt, md_table, pm, reduction, spread, write_csv


def _run_metrics(S: ReportSpec, case: dict) -> dict[str, str]:
    """The tuning metrics of a case's run: e_rms, e_max of its first error, and the control effort."""
    ekey = case.get("errors", list(S.errors))[0]
    return {"e_rms": f"rms({error_expr(S, ekey)})", "e_max": f"max(abs({error_expr(S, ekey)}))",
            **effort_metrics(S)}


def _variants(S: ReportSpec, ctrl: str, given: dict[str, Any]) -> list[Variant]:
    """[[tuning.cases]]: the cases a robust study judges every point on (none: the tuning case alone).

    Each: ``label``, ``case`` (a report case), ``set`` (parameters given), ``scale`` (factors on the scenario's
    values), ``point_scale`` (factors on the point's values, a margin: e.g. c 10 % higher), ``seeds`` (true: over
    the [tuning] seeds, or a list)."""
    t = S.tuning
    out = []
    for k, v in enumerate(t.get("cases", [])):
        where = f"{S.path}: [[tuning.cases]] #{k + 1}"
        case = S.case_by_name.get(v.get("case"))
        if case is None and v.get("case") in S._all_names:     # a case --quick leaves out
            continue
        if case is None:
            raise ConfigError(f"{where}: unknown case {v.get('case')!r}{did_you_mean(str(v.get('case')), S.case_by_name)}")
        if ctrl not in case["scenarios"]:
            continue
        scen = S.scenario(case, ctrl)
        fixed = {**scaled(scen, v.get("scale", {}), S.path), **v.get("set", {})}
        seeds = v.get("seeds", False)
        seeds = list(t.get("seeds", [])) if seeds is True else list(seeds or [])
        if seeds and "seed_parameter" not in t:
            raise ConfigError(f"{where}: seeds need [tuning] seed_parameter")
        point_scale = {n: f for n, f in v.get("point_scale", {}).items() if n in given}
        out.append(Variant(str(v.get("label", v["case"])), scen, fixed=fixed,
                           replicates={t["seed_parameter"]: seeds} if seeds else {},
                           metrics=_run_metrics(S, case), point_scale=point_scale))
    return out


def tune(S: ReportSpec, ctrl: str, out_dir: Path, scheduler: Any = None):
    """One controller's study on the tuning case or, with [[tuning.cases]], on several at once (their worst case
    or mean, `combine`), resumable from out_dir/tuning/<ctrl>."""
    t = S.tuning
    case = S.case_by_name[t["case"]]
    scenario = S.scenario(case, ctrl)
    variables = variables_from_table(t["variables"].get(ctrl, {}), f"{S.path}: [tuning.variables.{ctrl}]")
    given = {f"{name}.{k}": v for name, comp in load_scenario(scenario).components.items()
             for k, v in comp.parameters.items()}
    start = {v.name: given[v.name] for v in variables if v.name in given}
    study = Study(scenario, variables, _run_metrics(S, case), t["objective"], window=S.tuning_window,
                  stop_time=S.tuning_stop, evaluations=int(t.get("evaluations", 100)),
                  population=int(t.get("population", 10)), seed=int(t.get("seed", 0)),
                  start=start if len(start) == len(variables) else None,
                  replicates={t["seed_parameter"]: list(t["seeds"])} if t["case"] in t.get("noisy", []) else {},
                  where=f"{S.path}: [tuning] {ctrl}", variants=_variants(S, ctrl, {v.name for v in variables}),
                  combine=str(t.get("combine", "max")), compiled=S.compiled)
    return optimize(study, out_dir=out_dir / "tuning" / ctrl, workers=S.workers, scheduler=scheduler)


def judge(S: ReportSpec, tuned: dict[str, dict[str, Any]], out_dir: Path,
           scheduler: Any = None) -> dict[tuple[str, str], Any]:
    """Every case run with each controller's tuned parameters (over the seeds on noisy cases): summaries."""
    t = S.tuning
    out = {}
    for case in S.cases:
        errs = case.get("errors", list(S.errors))
        metrics = {}
        for e in errs:
            metrics.update({f"{e}_rms": f"rms({error_expr(S, e)})", f"{e}_max": f"max(abs({error_expr(S, e)}))"})
        metrics.update(effort_metrics(S))
        grid = {t["seed_parameter"]: list(t["seeds"])} if case["name"] in t.get("noisy", []) else {}
        for ctrl, best in tuned.items():
            if ctrl not in case["scenarios"]:
                continue
            recorded = set(load_scenario(S.scenario(case, ctrl)).output.variables or [])
            extremes = {f"{m}_{k}": f"{m}(col({sig!r}))" for k, sig in enumerate(S.validity) if sig in recorded
                        for m in ("min", "max")}
            sweep = Sweep(S.scenario(case, ctrl), grid=grid, fixed=best, metrics={**metrics, **extremes},
                          window=S.window, stop_time=S.stop, compiled=S.compiled,
                          where=f"{S.path}: tuned comparison {case['name']}/{ctrl}")
            out[(case["name"], ctrl)] = run_sweep(sweep, out_dir / "tuning" / "judged",
                                                  workers=S.workers if grid else 1, scheduler=scheduler)
    return out


def _judged_invalidity(S: ReportSpec, ok) -> str:
    """What left its [validity] range in any of a judged sweep's runs (their min/max metrics), "" when nothing."""
    extremes = {}
    for k, sig in enumerate(S.validity):
        if f"min_{k}" in ok:
            extremes[sig] = (float(ok[f"min_{k}"].min()), float(ok[f"max_{k}"].max()))
    return invalidity(extremes, S.validity)


def _command(S: ReportSpec, scenario: Path, params: dict[str, Any]) -> str:
    """The `cosim run` line that reproduces a tuned run (exact values: shortest round-trip repr)."""
    try:
        shown = os.path.relpath(scenario)
    except ValueError:
        shown = str(scenario)
    sets = " ".join(f"--set {k}={v!r}" for k, v in params.items())
    variant = "--compiled-components" if S.compiled else "--no-compiled-components"
    return f"cosim run {shown} --stop-time {S.stop!r} {variant} {sets} -o results/tuned.csv"


def tuned_section(S: ReportSpec, studies: dict, judged: dict, ctrls: list[str], out_dir: Path) -> list[str]:
    """Tables (error, effort, chattering per case and controller; tuned parameters and commands) and the
    convergence figure of the tuned comparison; writes tuned.csv."""
    t = S.tuning
    lab = {c: S.controllers[c].get("label", c) for c in ctrls}
    cu = S.signals.get("control_unit", "")
    budget = {c: len(r.history) for c, r in studies.items()}
    md = [f"### Tuned comparison: error, effort and chattering (tuned on {t['case']}, judged on every case)", "",
          f"Each controller: differential evolution, seed {t.get('seed', 0)}, population {t.get('population')}, "
          + ", ".join(f"{lab[c]} {n} evaluations" for c, n in budget.items())
          + f"; objective `{t['objective']}` (e = the case's first error, u in {cu}, "
          f"u_tv = total variation of u per second)"
          + (f" on the {t['case']} case" if not t.get("cases") else
             f", its {'worst case' if t.get('combine', 'max') == 'max' else 'mean'} over the tuning cases "
             + ", ".join(f"{v.get('label', v['case'])}" for v in t["cases"])
             + f"; tuning runs of {S.tuning_stop:g} s, window {S.tuning_window[0]:g} .. {S.tuning_window[1]:g} s")
          + f". Noisy cases: mean ± standard deviation over {len(t.get('seeds', []))} values of "
          f"{t.get('seed_parameter')}.", ""]
    header = ["case", "error", "controller", "RMS", "max", f"u RMS [{cu}]", f"u peak [{cu}]",
              f"u TV [{cu}/s]", "RMS vs " + lab[ctrls[0]] + " %"]
    rows, csv_rows, notes = [], [], []
    for case in S.cases:
        for ekey in case.get("errors", list(S.errors)):
            base_rms = None
            for ctrl in ctrls:
                summary = judged.get((case["name"], ctrl))
                if summary is None:
                    continue
                ok = summary[summary["status"] == "ok"]
                stats = {m: spread(ok[m]) for m in (f"{ekey}_rms", f"{ekey}_max", "u_rms", "u_peak", "u_tv")}
                rms = stats[f"{ekey}_rms"]
                if ctrl == ctrls[0]:
                    base_rms = rms[0]
                red = reduction(base_rms, rms[0]) if base_rms is not None and ctrl != ctrls[0] else math.nan
                failed = len(summary) - len(ok)
                why = _judged_invalidity(S, ok)
                if why:
                    notes.append(f"† {case.get('label', case['name'])}, {lab[ctrl]}: {why}")
                rows.append([case.get("label", case["name"]) + (" (tuning case)" if case["name"] == t["case"] else ""),
                             S.errors[ekey].get("label", ekey), lab[ctrl]]
                            + [pm(st[0], st[1], st[4]) + (" †" if why and k == 0 else "")
                               for k, st in enumerate(stats.values())] + [fmt(red, 2)]
                            + ([f"{failed} runs failed"] if failed else []))
                csv_rows.append([case["name"], ekey, ctrl, rms[4], *[x for st in stats.values() for x in st[:4]],
                                 red])
    md += [md_table(header, rows), ""] + [f"* {n}" for n in dict.fromkeys(notes)] + ([""] if notes else [])
    write_csv(out_dir / "tuned.csv", ["case", "error", "controller", "runs"]
               + [f"{m}_{s}" for m in ("rms", "max", "u_rms", "u_peak", "u_tv") for s in ("mean", "std", "min", "max")]
               + ["rms_reduction_pct"], csv_rows)
    md += ["Tuned parameters (bounds in the spec; `cosim run` lines below reproduce the tuning-case runs):", ""]
    names = []
    for r in studies.values():
        names += [v.name for v in r.study.variables if v.name not in names]
    prow = [[name] + [next((f"{fmt(float(r.best[name]), 4)} (in {v.low:g} .. {v.high:g})"
                            for v in r.study.variables if v.name == name), "") for r in studies.values()]
            for name in names]
    md += [md_table(["parameter"] + [lab[c] for c in studies], prow), ""]
    md += ["Objective of the best point: " + ", ".join(
        f"{lab[c]} {r.value:.4g} (" + ", ".join(f"{k} {v:.4g}" for k, v in r.metrics.items()) + ")"
        for c, r in studies.items()), ""]
    case = S.case_by_name[t["case"]]
    md += ["```sh"] + [_command(S, S.scenario(case, c), r.best) for c, r in studies.items()] + ["```", ""]
    _convergence_figure(S, studies, lab, out_dir)
    md += ["![convergence of the tuning studies](fig_tuning_convergence.png)", ""]
    return md


def _convergence_figure(S: ReportSpec, studies: dict, lab: dict[str, str], out_dir: Path) -> None:
    """fig_tuning_convergence.png: the best objective so far against evaluations, per controller."""
    t = S.tuning
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c, r in studies.items():
        x, y = r.convergence()
        ax.plot(x, y, lw=1.2, label=lab[c])
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    unit = t.get("objective_unit")               # a mixed objective (error + weighted effort) has none
    ax.set_ylabel("best objective so far" + (f" [{unit}]" if unit else ""))
    on = f"{len(t['cases'])} cases ({t.get('combine', 'max')})" if t.get("cases") else t["case"]
    fig.suptitle(f"tuning on {on}: differential evolution, same budget", fontsize=10, x=0.02, ha="left")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=len(studies), fontsize=8, frameon=False)
    save(fig, out_dir / "fig_tuning_convergence.png")
