"""Comparison reports: run a set of scenarios for two or more controllers and tabulate and plot the errors.

Everything specific to an application is in the spec file (TOML, see scenarios/paper_report.toml); this module only
knows the vocabulary of the spec:

* ``stop``, ``window = [t0, t1]`` (the steady-state window), ``workers``, ``[quick]`` (stop, window, cases: the
  names kept, variations: how many robustness variations, evaluations/population/seeds: the tuning budget);
* ``[controllers.KEY]`` with ``label`` and optionally ``gain`` (a signal plotted over time); the first controller
  is the baseline the others' reductions are computed against;
* ``[errors.KEY]``: ``signal - minus``, each a recorded "component.variable" column;
* ``[[cases]]``: ``name``, ``label``, ``scenarios = {controller: path}``, ``errors`` (keys), ``paper`` (the published
  values per error: one number per controller and/or ``reduction`` in percent), ``zoom``, ``figures``;
* ``[[comparisons]]``: ``name``, ``label``, ``overrides.<controller> = {...}``, or ``tune = true``: every case run
  with each controller's parameters from the ``[tuning]`` study;
* ``[tuning]``: ``case`` (tuned there, on its first error), ``evaluations`` (the same budget for every controller),
  ``population``, ``seed``, ``objective`` (an expression over the run metrics ``e_rms``, ``e_max`` of the error and
  ``u_rms``, ``u_peak``, ``u_tv`` of the ``[signals] control`` signal times ``control_scale``; ``u_tv`` is its total
  variation per second), ``seed_parameter``, ``seeds`` and ``noisy`` (cases judged over those seeds; a noisy
  tuning case is also tuned on the mean over them), and
  ``[tuning.variables.<controller>]`` with ``"comp.var" = { low, high, scale = "log", integer = true }``;
* ``[robustness]``: ``settings`` (comparison name(s)), ``cases``, ``variations = [{label, scale = {...}}]``, each
  scale multiplying the value the scenario gives a parameter; a variation's own ``cases`` replace the table's;
* a case's ``actual`` replaces ``[signals] actual`` in its figures.

Tuning is a differential-evolution study per controller (cosim.studies.optimization: batches of sweep cases; with
``resume``, from the journals in ``out_dir/tuning/<controller>``); the tuned parameters are then judged on every
case (sweeps over the seeds of the noisy cases). The comparison and robustness runs, whose whole recordings the figures need, go through the
engine (cosim.formats.scenario.load_scenario, cosim.master.execution.run_scenario) in parallel processes.
Outputs in ``out_dir``: ``report.md``, ``comparison.csv``, ``tuned.csv`` (the tuned comparison per case, controller
and error, mean and spread over seeds), ``tuning/<controller>/history.csv`` (every evaluation of a study),
``robustness.csv``, PNG figures and ``runs/*.csv`` (every comparison and robustness run).
"""
from __future__ import annotations

import math
import os
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError, CosimError, did_you_mean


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
    from cosim.master.execution import run_scenario
    from cosim.formats.load import load_scenario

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
        self.tuning: dict[str, Any] = dict(d.get("tuning", {}))
        self._all_names = [c.get("name") for c in d.get("cases", [])]
        if quick:
            q = d.get("quick", {})
            self.stop = float(q.get("stop", self.stop))
            self.window = tuple(float(x) for x in q.get("window", self.window))
            for key in ("evaluations", "population"):
                if key in q:
                    self.tuning[key] = q[key]
            if "seeds" in q:
                self.tuning["seeds"] = list(self.tuning.get("seeds", []))[: int(q["seeds"])]
            if "cases" in q:
                keep = set(q["cases"])
                d["cases"] = [c for c in d.get("cases", []) if c.get("name") in keep]
                rob = dict(d.get("robustness", {}))
                rob["cases"] = [c for c in rob.get("cases", []) if c in keep]
                rob["variations"] = [{**v, "cases": [c for c in v["cases"] if c in keep]} if "cases" in v else v
                                     for v in rob.get("variations", [])]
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
        if any(c.get("tune") for c in self.comparisons):
            self._check_tuning()
        self.robustness: dict = d.get("robustness", {})

    def _check_tuning(self) -> None:
        t, where = self.tuning, f"{self.path}: [tuning]"
        for key in ("case", "objective", "variables"):
            if key not in t:
                raise ConfigError(f"{where} needs {key!r} (a comparison has tune = true)")
        if t["case"] not in self.case_by_name:
            raise ConfigError(f"{where} case: unknown case {t['case']!r}{did_you_mean(t['case'], self.case_by_name)}")
        for ctrl in t["variables"]:
            if ctrl not in self.controllers:
                raise ConfigError(f"{where} variables: unknown controller {ctrl!r}"
                                  f"{did_you_mean(ctrl, self.controllers)}")
        for name in t.get("noisy", []):
            if name not in self._all_names:
                raise ConfigError(f"{where} noisy: unknown case {name!r}{did_you_mean(name, self._all_names)}")
        if t.get("noisy") and ("seed_parameter" not in t or not t.get("seeds")):
            raise ConfigError(f"{where}: noisy cases need seed_parameter and seeds")

    def scenario(self, case: dict, ctrl: str) -> Path:
        return (self.base / case["scenarios"][ctrl]).resolve()


def _error_expr(S: "_Spec", ekey: str) -> str:
    e = S.errors[ekey]
    return f"col({e['signal']!r}) - col({e['minus']!r})"


def _effort_metrics(S: "_Spec") -> dict[str, str]:
    """Effort and chattering of the control signal (times control_scale): RMS, peak, total variation per second."""
    u, k = f"col({S.signals.get('control', 'controller.u')!r})", float(S.signals.get("control_scale", 1.0))
    return {"u_rms": f"{k!r} * rms({u})", "u_peak": f"{k!r} * max(abs({u}))",
            "u_tv": f"{k!r} * sum(abs(diff({u}))) / ptp(time)"}


def _tune(S: "_Spec", ctrl: str, out_dir: Path, scheduler: Any = None):
    """One controller's study on the tuning case (cosim.studies.optimization), resumable from out_dir/tuning/<ctrl>."""
    from cosim.studies.optimization import Study, optimize, variables_from_table
    from cosim.formats.load import load_scenario

    t = S.tuning
    case = S.case_by_name[t["case"]]
    scenario = S.scenario(case, ctrl)
    ekey = case.get("errors", list(S.errors))[0]
    metrics = {"e_rms": f"rms({_error_expr(S, ekey)})", "e_max": f"max(abs({_error_expr(S, ekey)}))",
               **_effort_metrics(S)}
    variables = variables_from_table(t["variables"].get(ctrl, {}), f"{S.path}: [tuning.variables.{ctrl}]")
    given = {f"{name}.{k}": v for name, comp in load_scenario(scenario).components.items()
             for k, v in comp.parameters.items()}
    start = {v.name: given[v.name] for v in variables if v.name in given}
    study = Study(scenario, variables, metrics, t["objective"], window=S.window, stop_time=S.stop,
                  evaluations=int(t.get("evaluations", 100)), population=int(t.get("population", 10)),
                  seed=int(t.get("seed", 0)), start=start if len(start) == len(variables) else None,
                  replicates={t["seed_parameter"]: list(t["seeds"])} if t["case"] in t.get("noisy", []) else {},
                  where=f"{S.path}: [tuning] {ctrl}")
    return optimize(study, out_dir=out_dir / "tuning" / ctrl, workers=S.workers, scheduler=scheduler)


def _judge(S: "_Spec", tuned: dict[str, dict[str, Any]], out_dir: Path,
           scheduler: Any = None) -> dict[tuple[str, str], Any]:
    """Every case run with each controller's tuned parameters (over the seeds on noisy cases): summaries."""
    from cosim.studies.sweep import Sweep, run_sweep

    t = S.tuning
    out = {}
    for case in S.cases:
        errs = case.get("errors", list(S.errors))
        metrics = {}
        for e in errs:
            metrics.update({f"{e}_rms": f"rms({_error_expr(S, e)})", f"{e}_max": f"max(abs({_error_expr(S, e)}))"})
        metrics.update(_effort_metrics(S))
        grid = {t["seed_parameter"]: list(t["seeds"])} if case["name"] in t.get("noisy", []) else {}
        for ctrl, best in tuned.items():
            if ctrl not in case["scenarios"]:
                continue
            sweep = Sweep(S.scenario(case, ctrl), grid=grid, fixed=best, metrics=metrics, window=S.window,
                          stop_time=S.stop, where=f"{S.path}: tuned comparison {case['name']}/{ctrl}")
            out[(case["name"], ctrl)] = run_sweep(sweep, out_dir / "tuning" / "judged",
                                                  workers=S.workers if grid else 1, scheduler=scheduler)
    return out


def _command(S: "_Spec", scenario: Path, params: dict[str, Any]) -> str:
    """The `cosim run` line that reproduces a tuned run (exact values: shortest round-trip repr)."""
    try:
        shown = os.path.relpath(scenario)
    except ValueError:
        shown = str(scenario)
    sets = " ".join(f"--set {k}={v!r}" for k, v in params.items())
    return f"cosim run {shown} --stop-time {S.stop!r} {sets} -o results/tuned.csv"


def _spread(values: Any) -> tuple[float, float, float, float, int]:
    """(mean, std, min, max, n) of the finite values."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (math.nan, math.nan, math.nan, math.nan, 0)
    return (float(v.mean()), float(v.std()), float(v.min()), float(v.max()), int(v.size))


def _pm(mean: float, std: float, n: int) -> str:
    return _fmt(mean) if n <= 1 else f"{_fmt(mean)} ± {_fmt(std, 2)}"


def _tuned_section(S: "_Spec", studies: dict, judged: dict, ctrls: list[str], out_dir: Path) -> list[str]:
    """Tables (error, effort, chattering per case and controller; tuned parameters and commands) and the
    convergence figure of the tuned comparison; writes tuned.csv."""
    t = S.tuning
    lab = {c: S.controllers[c].get("label", c) for c in ctrls}
    cu = S.signals.get("control_unit", "")
    budget = {c: len(r.history) for c, r in studies.items()}
    md = [f"### Tuned comparison: error, effort and chattering (tuned on {t['case']}, judged on every case)", "",
          f"Each controller: differential evolution, seed {t.get('seed', 0)}, population {t.get('population')}, "
          + ", ".join(f"{lab[c]} {n} evaluations" for c, n in budget.items())
          + f"; objective `{t['objective']}` on the {t['case']} case (e = its first error, u in {cu}, "
          f"u_tv = total variation of u per second). Noisy cases: mean ± standard deviation over "
          f"{len(t.get('seeds', []))} values of {t.get('seed_parameter')}.", ""]
    header = ["case", "error", "controller", "RMS", "max", f"u RMS [{cu}]", f"u peak [{cu}]",
              f"u TV [{cu}/s]", "RMS vs " + lab[ctrls[0]] + " %"]
    rows, csv_rows = [], []
    for case in S.cases:
        for ekey in case.get("errors", list(S.errors)):
            base_rms = None
            for ctrl in ctrls:
                summary = judged.get((case["name"], ctrl))
                if summary is None:
                    continue
                ok = summary[summary["status"] == "ok"]
                stats = {m: _spread(ok[m]) for m in (f"{ekey}_rms", f"{ekey}_max", "u_rms", "u_peak", "u_tv")}
                rms = stats[f"{ekey}_rms"]
                if ctrl == ctrls[0]:
                    base_rms = rms[0]
                red = _reduction(base_rms, rms[0]) if base_rms is not None and ctrl != ctrls[0] else math.nan
                failed = len(summary) - len(ok)
                rows.append([case.get("label", case["name"]) + (" (tuning case)" if case["name"] == t["case"] else ""),
                             S.errors[ekey].get("label", ekey), lab[ctrl]]
                            + [_pm(st[0], st[1], st[4]) for st in stats.values()] + [_fmt(red, 2)]
                            + ([f"{failed} runs failed"] if failed else []))
                csv_rows.append([case["name"], ekey, ctrl, rms[4], *[x for st in stats.values() for x in st[:4]],
                                 red])
    md += [_md_table(header, rows), ""]
    _write_csv(out_dir / "tuned.csv", ["case", "error", "controller", "runs"]
               + [f"{m}_{s}" for m in ("rms", "max", "u_rms", "u_peak", "u_tv") for s in ("mean", "std", "min", "max")]
               + ["rms_reduction_pct"], csv_rows)
    md += ["Tuned parameters (bounds in the spec; `cosim run` lines below reproduce the tuning-case runs):", ""]
    names = []
    for r in studies.values():
        names += [v.name for v in r.study.variables if v.name not in names]
    prow = [[name] + [next((f"{_fmt(float(r.best[name]), 4)} (in {v.low:g} .. {v.high:g})"
                            for v in r.study.variables if v.name == name), "") for r in studies.values()]
            for name in names]
    md += [_md_table(["parameter"] + [lab[c] for c in studies], prow), ""]
    md += ["Objective of the best point: " + ", ".join(
        f"{lab[c]} {r.value:.4g} (" + ", ".join(f"{k} {v:.4g}" for k, v in r.metrics.items()) + ")"
        for c, r in studies.items()), ""]
    case = S.case_by_name[t["case"]]
    md += ["```sh"] + [_command(S, S.scenario(case, c), r.best) for c, r in studies.items()] + ["```", ""]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for c, r in studies.items():
        x, y = r.convergence()
        ax.plot(x, y, lw=1.2, label=lab[c])
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best objective so far [N]")
    ax.set_title(f"tuning on {t['case']}: differential evolution, same budget", fontsize=10, loc="left")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(out_dir / "fig_tuning_convergence.png", dpi=90)
    plt.close(fig)
    md += ["![convergence of the tuning studies](fig_tuning_convergence.png)", ""]
    return md


# ------------------------------------------------------------------------------------------------
def make_report(spec: Path, out_dir: Path, quick: bool = False, scheduler: Any = None, resume: bool = False) -> Path:
    """Run everything the spec asks for and write the report; returns the path of the Markdown file.

    scheduler: a Dask scheduler address (or distributed.Client) for the tuning and judging sweeps; the runs whose
    recordings the figures need stay on local processes. resume: keep the tuning journals of an earlier report in
    out_dir and run only what they lack (a run's id hashes the scenario file, not the component configs or code
    it uses: resume only when those are unchanged); by default they are cleared first."""
    spec = Path(spec)
    out_dir = Path(out_dir)
    S = _Spec(spec, quick)
    if not resume and (out_dir / "tuning").is_dir():
        import shutil

        shutil.rmtree(out_dir / "tuning")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "runs").mkdir(exist_ok=True)
    ctrls = list(S.controllers)
    base_ctrl = ctrls[0]
    _prebuild(S)

    # 1. tuning studies --------------------------------------------------------------------------------
    studies = {}
    if any(c.get("tune") for c in S.comparisons):
        case = S.case_by_name[S.tuning["case"]]
        studies = {ctrl: _tune(S, ctrl, out_dir, scheduler) for ctrl in ctrls
                   if ctrl in case["scenarios"] and ctrl in S.tuning["variables"]}
    tuned = {ctrl: r.best for ctrl, r in studies.items()}
    judged = _judge(S, tuned, out_dir, scheduler) if studies else {}

    def overrides_for(comp: dict, case: dict, ctrl: str) -> dict[str, Any]:
        if comp.get("tune"):
            return dict(tuned.get(ctrl, {}))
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
        for cname in _robustness_cases(rob):
            case = S.case_by_name.get(cname)
            if case is None:
                raise ConfigError(f"{spec}: [robustness] cases: unknown case {cname!r}")
            for vi, var in enumerate(rob.get("variations", [])):
                if cname not in var.get("cases", rob.get("cases", [])):
                    continue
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
           + (" **Quick mode** (short runs, tiny tuning budget): not for conclusions." if quick else ""), ""]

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
        if comp.get("tune") and studies:
            md += _tuned_section(S, studies, judged, ctrls, out_dir)
        md += _figures(S, comp, results, ctrls, out_dir)
    _write_csv(out_dir / "comparison.csv", cmp_header, csv_rows)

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
            for cname in _robustness_cases(rob):
                case = S.case_by_name[cname]
                ekey = case.get("errors", list(S.errors))[0]
                for vi, var in enumerate(rob.get("variations", [])):
                    if cname not in var.get("cases", rob.get("cases", [])):
                        continue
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
    md += ["Files: comparison.csv, tuned.csv, tuning/<controller>/history.csv (every tuning evaluation), "
           "robustness.csv, runs/*.csv (one per comparison/robustness run).", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md))
    return path


def _robustness_cases(rob: dict) -> list[str]:
    """The robustness table's cases and those of its variations (a variation's own ``cases`` replace the table's,
    e.g. friction variations only on the cases with friction), in order of appearance."""
    own = (c for v in rob.get("variations", []) for c in v.get("cases", []))
    return list(dict.fromkeys([*rob.get("cases", []), *own]))


def _system_figure(scenario: Path, out_dir: Path) -> list[str]:
    """The loop's picture (cosim graph) for the report's first scenario."""
    from cosim.formats.diagram import scenario_picture

    target = scenario_picture(scenario, out_dir / "system.png")
    return ["## The loop", "", f"![The loop of {scenario.name}: boxes numbered in stepping order, the loop in colour]"
            f"({target.name})", "", f"The system of `{scenario.name}` (`cosim graph`; DOT text: `-o system.dot`).", ""]


def _prebuild(S: _Spec) -> None:
    """Load (and so build) every scenario once in this process, so that workers find the built FMUs cached."""
    from cosim.formats.load import load_scenario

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
    from cosim.formats.load import load_scenario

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
    ref, ctl = sig.get("reference"), sig.get("control")
    scale = float(sig.get("control_scale", 1.0))
    fu, cu = sig.get("force_unit", ""), sig.get("control_unit", "")
    md: list[str] = []
    for case in S.cases:
        if not case.get("figures", False):
            continue
        act = case.get("actual", sig.get("actual"))          # a case may plot another force (the delivered one)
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
            ax[2].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize=8, frameon=False)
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
                from cosim.studies.plots import scenario_units

                unit = scenario_units(S.scenario(case, ctrl)).get(gain)
                fig, a = plt.subplots(figsize=(8, 3))
                a.plot(t, df[gain], lw=0.8)
                a.set_xlabel("time [s]")
                a.set_ylabel(f"{gain} [{unit}]" if unit else gain)
                a.grid(alpha=0.3)
                a.set_title(f"{lab} adaptive gain, {case.get('label', case['name'])}\n"
                            f"{comp.get('label', comp['name'])}", fontsize=10)
                fig.tight_layout()
                gname = f"fig_{comp['name']}_{case['name']}_{ctrl}_gain.png"
                fig.savefig(out_dir / gname, dpi=90)
                plt.close(fig)
                md.append(f"![{lab} gain, {case['name']}]({gname})")
    return md + [""] if md else []
