"""Comparison reports: run a set of scenarios for two or more controllers and tabulate and plot the errors.

Everything specific to an application is in the spec file (TOML, see scenarios/paper_report.toml); this module only
knows the vocabulary of the spec:

* ``compiled_components`` (default true: every run uses the compiled variant of each component that has one,
  cosim.formats.variants; false: the plain Python components, the reference they are checked against);
* ``stop``, ``window = [t0, t1]`` (the steady-state window), ``workers``, ``[quick]`` (stop, window, cases: the
  names kept, variations: how many robustness variations, evaluations/population/seeds: the tuning budget);
* ``[controllers.KEY]`` with ``label`` and optionally ``gain`` (a signal plotted over time); the first controller
  is the baseline the others' reductions are computed against;
* ``[errors.KEY]``: ``signal - minus``, each a recorded "component.variable" column;
* ``[[cases]]``: ``name``, ``label``, ``scenarios = {controller: path}``, ``errors`` (keys), ``paper`` (the published
  values per error: one number per controller and/or ``reduction`` in percent), ``zoom``, ``figures``;
* ``[[comparisons]]``: ``name``, ``label``, ``overrides.<controller> = {...}``, or ``tune = true``: every case run
  with each controller's parameters from the ``[tuning]`` study; optionally ``cases`` (names), ``stop`` and
  ``window`` (long runs: the table then also shows whether an adaptive gain stays bounded);
* ``[tuning]``: ``case`` (tuned there, on its first error), ``evaluations`` (the same budget for every controller),
  ``population``, ``seed``, ``objective`` (an expression over the run metrics ``e_rms``, ``e_max`` of the error and
  ``u_rms``, ``u_peak``, ``u_tv`` of the ``[signals] control`` signal times ``control_scale``; ``u_tv`` is its total
  variation per second), ``seed_parameter``, ``seeds`` and ``noisy`` (cases judged over those seeds; a noisy
  tuning case is also tuned on the mean over them), ``[[tuning.cases]]`` (a robust study: every point judged on
  each, ``label``, ``case``, ``set``, ``scale``, ``point_scale``, ``seeds``; ``combine = "max"`` or ``"mean"``;
  ``stop`` and ``window`` of the tuning runs), ``objective_unit``, and
  ``[tuning.variables.<controller>]`` with ``"comp.var" = { low, high, scale = "log", integer = true }``;
* ``[robustness]``: ``settings`` (comparison name(s)), ``cases``, ``variations = [{label, scale = {...}, set =
  {...}}]``, each scale multiplying the value the scenario gives a parameter, each set giving one (e.g. the
  controllers' one-sample computation delay); a variation's own ``cases`` replace the table's;
* ``[structure]``: the loop against the surface slope c with and without a sensor bias (exo/report/structure.py);
* ``[coupling]``: the plant pair exchanging faster than the controller, the coupling error (exo/report/coupling.py);
* ``[validity] ranges = {"comp.var" = [low, high]}``: a run whose signal leaves its range over the window is
  marked † in every table that shows it;
* a case's ``actual`` replaces ``[signals] actual`` in its figures.

Tuning is a differential-evolution study per controller (cosim.studies.optimization: batches of sweep cases; with
``resume``, from the journals in ``out_dir/tuning/<controller>``); the tuned parameters are then judged on every
case (sweeps over the seeds of the noisy cases). The comparison and robustness runs, whose whole recordings the figures need, go through the
engine (cosim.formats.scenario.load_scenario, cosim.master.simulation.run_scenario) in parallel processes.
Outputs in ``out_dir``: ``report.md``, ``comparison.csv``, ``tuned.csv`` (the tuned comparison per case, controller
and error, mean and spread over seeds), ``tuning/<controller>/history.csv`` (every evaluation of a study),
``robustness.csv``, PNG figures and ``runs/*.csv`` (every comparison and robustness run).
"""
from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from exo.report.coupling import coupling_jobs, coupling_section
from exo.report.figures import has_figures, make_figures, system_figure
from exo.report.runs import Job, Runs, prebuild, robustness_cases, scaled
from exo.report.spec import ReportSpec
from exo.report.structure import structure_jobs, structure_section
from exo.report.tables import fmt, md_table, reduction, write_csv
from exo.report.tuning import judge, tune, tuned_section


def make_report(spec: Path, out_dir: Path, quick: bool = False, scheduler: Any = None, resume: bool = False) -> Path:
    """Run everything the spec asks for and write the report; returns the path of the Markdown file.

    scheduler: a Dask scheduler address (or distributed.Client) for the tuning and judging sweeps; the runs whose
    recordings the figures need stay on local processes. resume: keep the tuning journals of an earlier report in
    out_dir and run only what they lack (a run's id hashes the scenario file, not the component configs or code
    it uses: resume only when those are unchanged); by default they are cleared first."""
    spec = Path(spec)
    out_dir = Path(out_dir)
    S = ReportSpec(spec, quick)
    if not resume and (out_dir / "tuning").is_dir():
        shutil.rmtree(out_dir / "tuning")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "runs").mkdir(exist_ok=True)
    ctrls = list(S.controllers)
    prebuild(S)
    rob_settings = robustness_settings(S)
    with Runs(S.errors, S.window, S.workers, S.validity, S.compiled) as runs:
        # 1. the runs that do not need the tuned parameters start at once, beside the tuning studies
        runs.submit([j for j in _jobs(S, {}, ctrls, rob_settings, out_dir) if not _needs_tuning(S, j)])
        loop = system_figure(S.scenario(S.cases[0], ctrls[0]), out_dir)     # drawn while the workers run
        studies = {}      # 2. tuning studies, judged on every case
        if any(c.get("tune") for c in S.comparisons):
            case = S.case_by_name[S.tuning["case"]]
            studies = {ctrl: tune(S, ctrl, out_dir, scheduler) for ctrl in ctrls
                       if ctrl in case["scenarios"] and ctrl in S.tuning["variables"]}
        tuned = {ctrl: r.best for ctrl, r in studies.items()}
        jobs = _jobs(S, tuned, ctrls, rob_settings, out_dir)
        runs.submit([j for j in jobs if _needs_tuning(S, j)])   # 3. the tuned runs, while the judging runs
        judged = judge(S, tuned, out_dir, scheduler) if studies else {}
        results = runs.results(jobs)
    md: list[str] = [f"# {S.title}", ""]
    if S.notes:
        md += [S.notes, ""]
    md += [f"Runs of {S.stop:g} s; steady-state window {S.window[0]:g} .. {S.window[1]:g} s."
           + (" **Quick mode** (short runs, tiny tuning budget): not for conclusions." if quick else ""), ""]
    md += loop
    md += _comparison_sections(S, results, ctrls, studies, judged, out_dir)
    md += structure_section(S, results, out_dir)
    md += coupling_section(S, results, out_dir)
    if rob_settings:
        md += _robustness_section(S, results, ctrls, rob_settings, out_dir)
    md += ["Files: comparison.csv, tuned.csv, tuning/<controller>/history.csv (every tuning evaluation), "
           "robustness.csv, runs/*.csv (one per comparison/robustness run).", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md))
    return path


def _jobs(S: ReportSpec, tuned: dict[str, dict[str, Any]], ctrls: list[str], rob_settings: list[str],
          out_dir: Path) -> list[Job]:
    """Every comparison, robustness, structure and coupling run, with their outputs (`tuned`: the studies' best
    parameters, {} before they are known)."""
    jobs = _comparison_jobs(S, tuned, ctrls) + robustness_jobs(S, tuned, ctrls, rob_settings)
    if S.structure:
        comp = _comparison_named(S, S.structure.get("settings"))
        jobs += structure_jobs(S, _overrides_for(comp, tuned, S.structure["controller"]) if comp else {})
    jobs += coupling_jobs(S, lambda sname, ctrl: _overrides_for(_comparison_named(S, sname), tuned, ctrl))
    return [_with_outputs(S, job, out_dir) for job in jobs]


def _needs_tuning(S: ReportSpec, job: Job) -> bool:
    """Whether a job runs a tuned comparison's parameters: keys ("cmp" | "rob" | "cpl", comparison, ...) and
    ("str", ...) with the [structure] settings."""
    tuned = {c["name"] for c in S.comparisons if c.get("tune")}
    return (S.structure.get("settings") if job.key[0] == "str" else job.key[1]) in tuned


def _with_outputs(S: ReportSpec, job: Job, out_dir: Path) -> Job:
    """The job writing its CSV (runs/*.csv: every run whose recording the report keeps) and drawing its figures
    where it runs; a robustness run returns its metrics only."""
    if not job.keep:
        return job
    kind, name = job.key[0], job.key[1]
    figures = None
    if kind == "cmp":
        comp, case = _comparison_named(S, name), S.case_by_name[job.key[2]]
        if has_figures(comp, case):
            figures = (S, comp, case, job.key[3], out_dir)
    return dataclasses.replace(job, csv=out_dir / "runs" / ("_".join(str(k) for k in job.key[1:]) + ".csv"),
                               figures=figures, keep=kind != "rob")


def _overrides_for(comp: dict, tuned: dict[str, dict[str, Any]], ctrl: str) -> dict[str, Any]:
    """A controller's parameters in a comparison: the tuned ones, or the comparison's own overrides."""
    if comp.get("tune"):
        return dict(tuned.get(ctrl, {}))
    return dict(comp.get("overrides", {}).get(ctrl, {}))


def _comparison_named(S: ReportSpec, name: str | None) -> dict | None:
    """The comparison called `name` (None: no name given), or a clear error."""
    if name is None:
        return None
    for c in S.comparisons:
        if c["name"] == name:
            return c
    raise ConfigError(f"{S.path}: unknown comparison {name!r}{did_you_mean(name, [c['name'] for c in S.comparisons])}")


def _comparison_jobs(S: ReportSpec, tuned: dict, ctrls: list[str]) -> list[Job]:
    jobs = []
    for comp in S.comparisons:
        stop, window = S.comparison_span(comp)
        jobs += [Job(("cmp", comp["name"], case["name"], ctrl), S.scenario(case, ctrl),
                     _overrides_for(comp, tuned, ctrl), stop, window=window)
                 for case in S.comparison_cases(comp) for ctrl in ctrls if ctrl in case["scenarios"]]
    return jobs


def robustness_settings(S: ReportSpec) -> list[str]:
    """[robustness] settings: the comparisons whose parameters the robustness runs use, checked."""
    settings = S.robustness.get("settings", [])
    settings = [settings] if isinstance(settings, str) else list(settings)
    names = {c["name"] for c in S.comparisons}
    for sname in settings:
        if sname not in names:
            raise ConfigError(f"{S.path}: [robustness] settings: unknown comparison {sname!r}")
    return settings


def _robustness_variations(S: ReportSpec, cname: str) -> list[tuple[int, dict]]:
    """The (index, variation) pairs that apply to the case `cname`."""
    rob = S.robustness
    return [(vi, var) for vi, var in enumerate(rob.get("variations", []))
            if cname in var.get("cases", rob.get("cases", []))]


def robustness_jobs(S: ReportSpec, tuned: dict, ctrls: list[str], settings: list[str]) -> list[Job]:
    """The robustness runs: per setting, case, variation and controller, the setting's parameters (the tuned ones
    from `tuned`) with the variation's scale and set."""
    comp_by_name = {c["name"]: c for c in S.comparisons}
    jobs = []
    for sname in settings:
        for cname in robustness_cases(S.robustness):
            case = S.case_by_name.get(cname)
            if case is None:
                raise ConfigError(f"{S.path}: [robustness] cases: unknown case {cname!r}")
            for vi, var in _robustness_variations(S, cname):
                for ctrl in ctrls:
                    if ctrl not in case["scenarios"]:
                        continue
                    ov = _overrides_for(comp_by_name[sname], tuned, ctrl)
                    ov.update(scaled(S.scenario(case, ctrl), var.get("scale", {}), S.path))
                    ov.update(var.get("set", {}))
                    jobs.append(Job(("rob", sname, cname, vi, ctrl), S.scenario(case, ctrl), ov, S.stop))
    return jobs


def _metrics_of(results: dict, key: tuple, ekey: str) -> tuple[float, float]:
    o = results.get(key)
    return o.metrics.get(ekey, (math.nan, math.nan)) if o else (math.nan, math.nan)


def _comparison_header(S: ReportSpec, ctrls: list[str]) -> list[str]:
    label = {c: S.controllers[c].get("label", c) for c in ctrls}
    header = ["comparison", "case", "error"]
    header += [f"{label[c]} {m}" for c in ctrls for m in ("max", "RMS")]
    header += [f"{label[c]} reduction of {m} %" for c in ctrls[1:] for m in ("max", "RMS")]
    return header + [f"paper {label[c]}" for c in ctrls] + ["paper reduction %"] + [f"{label[c]} validity"
                                                                                   for c in ctrls]


def _mark(cells: list[str], results: dict, keys: dict[str, tuple], ctrls: list[str], notes: list[str],
          where: str, label: dict[str, str]) -> list[str]:
    """Mark (†) the max cell of each controller whose run left the model's validity; a note says what left it."""
    out = []
    for ci, c in enumerate(ctrls):
        o = results.get(keys[c])
        if o is not None and o.invalid:
            cells[2 * ci] += " †"
            notes.append(f"† {where}, {label[c]}: {o.invalid}")
        out.append(o.invalid if o is not None else "")
    return out


def _validity_note(S: ReportSpec, notes: list[str]) -> list[str]:
    if not S.validity:
        return []
    head = ("Validity (" + ", ".join(f"{s} in [{lo:g}, {hi:g}]" for s, (lo, hi) in S.validity.items())
            + ", over the steady-state window): ")
    return [head + ("every run inside." if not notes else "runs marked † left it:"), ""] + \
        [f"* {n}" for n in dict.fromkeys(notes)] + ([""] if notes else [])


def _comparison_sections(S: ReportSpec, results: dict, ctrls: list[str], studies: dict, judged: dict,
                         out_dir: Path) -> list[str]:
    """One section per comparison: its table (also comparison.csv), failed runs, tuned section and figures."""
    header = _comparison_header(S, ctrls)
    label = {c: S.controllers[c].get("label", c) for c in ctrls}
    md: list[str] = []
    csv_rows: list[list[Any]] = []
    for comp in S.comparisons:
        md += [f"## {comp.get('label', comp['name'])}", ""]
        stop, window = S.comparison_span(comp)
        if (stop, window) != (S.stop, S.window):
            md += [f"Runs of {stop:g} s; steady-state window {window[0]:g} .. {window[1]:g} s.", ""]
        rows, notes = [], []
        for case in S.comparison_cases(comp):
            for ekey in case.get("errors", list(S.errors)):
                per = {c: _metrics_of(results, ("cmp", comp["name"], case["name"], c), ekey) for c in ctrls}
                vals: list[Any] = [x for c in ctrls for x in per[c]]
                for c in ctrls[1:]:
                    vals += [reduction(per[ctrls[0]][0], per[c][0]), reduction(per[ctrls[0]][1], per[c][1])]
                paper = case.get("paper", {}).get(ekey, {})
                vals += [paper.get(c) for c in ctrls] + [paper.get("reduction")]
                labels = [case.get("label", case["name"]), S.errors[ekey].get("label", ekey)]
                cells = [fmt(v) if not isinstance(v, str) else v for v in vals]
                keys = {c: ("cmp", comp["name"], case["name"], c) for c in ctrls}
                why = _mark(cells, results, keys, ctrls, notes, labels[0], label)
                csv_rows.append([comp["name"], *labels, *vals, *why])
                rows.append(labels + cells)
        md += [md_table(header[1:-len(ctrls)], rows), ""] + _validity_note(S, notes)
        md += [f"* run {k[2]} / {k[3]} failed: {o.error}" for k, o in results.items()
               if k[0] == "cmp" and k[1] == comp["name"] and o.error]
        if stop > S.stop:
            md += _gain_drift(S, comp, results, ctrls, window)
        if comp.get("tune") and studies:
            md += tuned_section(S, studies, judged, ctrls, out_dir)
        md += make_figures(S, comp, results, ctrls)
    write_csv(out_dir / "comparison.csv", header, csv_rows)
    return md


def _gain_drift(S: ReportSpec, comp: dict, results: dict, ctrls: list[str], window: tuple[float, float]) -> list[str]:
    """Long runs: does an adaptive gain stay bounded? Its largest value over the report's window and over this
    comparison's late window, per case."""
    rows = []
    for case in S.comparison_cases(comp):
        for c in ctrls:
            gain, o = S.controllers[c].get("gain"), results.get(("cmp", comp["name"], case["name"], c))
            if not gain or o is None or o.frame is None or gain not in o.frame:
                continue
            t, k = o.frame["time"].to_numpy(), o.frame[gain].to_numpy()
            early = k[(t >= S.window[0]) & (t <= S.window[1])]
            late = k[(t >= window[0]) & (t <= window[1])]
            if early.size and late.size:
                rows.append([case.get("label", case["name"]), S.controllers[c].get("label", c),
                             fmt(float(np.max(np.abs(early)))), fmt(float(np.max(np.abs(late)))),
                             fmt(float(np.max(np.abs(late))) / float(np.max(np.abs(early))))])
    if not rows:
        return []
    return ["", "Adaptive gain over the run (bounded: the ratio stays near 1 or falls):", "",
            md_table(["case", "controller", f"max |gain|, {S.window[0]:g} .. {S.window[1]:g} s",
                       f"max |gain|, {window[0]:g} .. {window[1]:g} s", "ratio"], rows), ""]


def _robustness_section(S: ReportSpec, results: dict, ctrls: list[str], settings: list[str], out_dir: Path) -> list[str]:
    """The robustness table (also robustness.csv): each setting, case and variation, the first error."""
    label = {c: S.controllers[c].get("label", c) for c in ctrls}
    header = ["settings", "case", "variation", "error"] + [f"{label[c]} {m}" for c in ctrls for m in ("max", "RMS")]
    header += [f"{label[c]} reduction of RMS %" for c in ctrls[1:]]
    rows, cells, notes = [], [], []
    for sname in settings:
        for cname in robustness_cases(S.robustness):
            case = S.case_by_name[cname]
            ekey = case.get("errors", list(S.errors))[0]
            for vi, var in _robustness_variations(S, cname):
                per = {c: _metrics_of(results, ("rob", sname, cname, vi, c), ekey) for c in ctrls}
                vals = [x for c in ctrls for x in per[c]] + [reduction(per[ctrls[0]][1], per[c][1]) for c in ctrls[1:]]
                labels = [sname, case.get("label", cname), var.get("label", str(vi)), S.errors[ekey].get("label", ekey)]
                shown = [fmt(v) for v in vals]
                keys = {c: ("rob", sname, cname, vi, c) for c in ctrls}
                why = _mark(shown, results, keys, ctrls, notes, f"{sname}, {labels[1]}, {labels[2]}", label)
                rows.append(labels + vals + why)
                cells.append(labels + shown)
    write_csv(out_dir / "robustness.csv", header + [f"{label[c]} validity" for c in ctrls], rows)
    return ["## Robustness: plant off from the model the observer and controller assume", "",
            md_table(header, cells), ""] + _validity_note(S, notes)
