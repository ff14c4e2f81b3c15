"""Where `cosim report` spends its time: wall and CPU (this process and its worker processes) of each phase.

    python benchmarks/report_phases.py [-o DIR] [--quick] [--profile FILE] [spec]
    python benchmarks/report_phases.py --per-run 40 [spec]


Phases of the master process: prebuild (every scenario loaded and its FMUs built once), tuning (one
differential-evolution study per controller: batches of sweeps), judging (the tuned parameters on every case),
runs wait (the master waiting for the comparison, robustness, structure and coupling runs, which go to their own
workers as soon as their parameters are known: most of them during tuning), other (building the job lists, the
tables and the master's figures). CPU counts the worker processes too (finished and alive), so a phase's CPU
includes the report runs that went on meanwhile; their own CPU (run, CSVs, figures) is printed below by kind,
and "master CPU" is this process alone (the studies' bookkeeping, the job lists, the tables): work on the
critical path that no worker takes over. With every core kept busy, the wall on a quiet machine is about the
total CPU over the cores (printed last); on a shared machine the wall says little. The machine's load average is printed before and
after: on a shared machine other jobs slow every phase. --profile writes the master process's cProfile stats.

--per-run N: the cost of one report run (the spec's first N robustness runs, with their CSVs) built afresh
(load_scenario with the run's overrides, run_scenario: what the report did before) against a run on the process's
kept system (cosim.studies.worker.run_kept: reset and the run's parameters), and kept with the native kernel's
library name hashed from kernel.c at every call (as before it was cached), alternating in the same minutes: CPU
and wall per run and the ratio; the rows are checked equal.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import exo.report as report

ROOT = Path(__file__).resolve().parents[1]


def _cpu() -> float:
    """CPU seconds of this process and every child, finished or alive."""
    import psutil

    t = os.times()
    total = t.user + t.system + t.children_user + t.children_system
    for child in psutil.Process().children(recursive=True):
        try:
            c = child.cpu_times()
            total += c.user + c.system
        except psutil.Error:
            pass
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", default=str(ROOT / "scenarios" / "paper_report.toml"))
    ap.add_argument("-o", "--output", default="results/report-bench")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--profile", help="write the master process's cProfile stats to this file")
    ap.add_argument("--per-run", type=int, metavar="N", help="time N runs built afresh against kept (no report)")
    args = ap.parse_args()
    if args.per_run:
        per_run(Path(args.spec), args.per_run, Path(args.output))
        return

    phases: list[tuple[str, float, float, float]] = []
    outcomes: list = []
    names = {"prebuild": "prebuild", "tune": "tuning", "judge": "judging"}

    def timed(fn, label, keep=None):
        def wrapper(*a, **kw):
            w0, c0, m0 = time.perf_counter(), _cpu(), time.process_time()
            try:
                out = fn(*a, **kw)
                if keep is not None:
                    keep.extend(out.values())
                return out
            finally:
                phases.append((label, time.perf_counter() - w0, _cpu() - c0, time.process_time() - m0))
        return wrapper

    for attr, label in names.items():
        setattr(report, attr, timed(getattr(report, attr), label))
    report.Runs.results = timed(report.Runs.results, "runs wait", outcomes)
    load0 = os.getloadavg()
    w0, c0, m0 = time.perf_counter(), _cpu(), time.process_time()
    if args.profile:
        import cProfile

        cProfile.runctx("report.make_report(Path(args.spec), Path(args.output), quick=args.quick)",
                        globals(), {"report": report, "Path": Path, "args": args}, args.profile)
    else:
        report.make_report(Path(args.spec), Path(args.output), quick=args.quick)
    wall, cpu, master = time.perf_counter() - w0, _cpu() - c0, time.process_time() - m0
    totals: dict[str, list[float]] = {}
    for label, *values in phases:
        acc = totals.setdefault(label, [0.0, 0.0, 0.0])
        for k, v in enumerate(values):
            acc[k] += v
    rest = [x - sum(t[k] for t in totals.values()) for k, x in enumerate((wall, cpu, master))]
    print(f"report {'--quick ' if args.quick else ''}{Path(args.spec).name}; load average before "
          f"{load0[0]:.2f}, after {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    print(f"{'phase':<10} {'wall s':>8} {'CPU s':>8} {'master CPU s':>13} {'share of wall':>14}")
    for label, (w, c, m) in [*totals.items(), ("other", rest)]:
        print(f"{label:<10} {w:8.2f} {c:8.2f} {m:13.2f} {100 * w / wall:13.1f}%")
    print(f"{'total':<10} {wall:8.2f} {cpu:8.2f} {master:13.2f} {100.0:13.1f}%")
    kinds: dict[str, list[float]] = {}
    for o in outcomes:
        if o.cpu:               # the first job of each run (the others share it)
            acc = kinds.setdefault("figure runs" if o.figures else {"cmp": "comparison", "rob": "robustness",
                                   "str": "structure", "cpl": "coupling"}.get(o.key[0], o.key[0]), [0, 0.0])
            acc[0] += 1
            acc[1] += o.cpu
    print(f"report runs: {len(outcomes)} jobs, {sum(n for n, _ in kinds.values())} runs; CPU in their workers "
          "(run, CSVs, figures), counted in the phases above:")
    for kind, (n, c) in kinds.items():
        print(f"  {kind:<12} {n:4d} runs {c:8.2f} s")
    cores = os.cpu_count() or 1
    print(f"CPU / {cores} cores = {cpu / cores:.1f} s: the wall on a quiet machine whose cores the report keeps busy")


def per_run(spec: Path, n: int, out: Path) -> None:
    import tempfile

    from cosim.formats.load import load_scenario
    from cosim.master.simulation import run_scenario
    from cosim.studies.worker import clear_cache, run_kept
    from exo.report.spec import ReportSpec

    S = ReportSpec(spec, False)
    ctrls = list(S.controllers)
    jobs = report.robustness_jobs(S, {}, ctrls, report.robustness_settings(S))[:n]
    folder = Path(tempfile.mkdtemp(prefix="report-per-run-"))

    def fresh(job, csv):
        sc = load_scenario(job.scenario, overrides=dict(job.overrides), stop_time=job.stop, compiled=S.compiled)
        return run_scenario(sc, csv=csv, progress=False)

    def kept(job, csv):
        return run_kept(job.scenario, job.overrides, job.stop, S.compiled, csv=csv)

    def kept_hashing(job, csv):             # the kernel's library name hashed at every call, as before
        from cosim.core import c_library as build  # the kernel goes through its library_path

        found = build.library_path
        build.library_path = lambda *a: (build._PATHS.clear(), found(*a))[1]
        try:
            return kept(job, csv)
        finally:
            build.library_path = found

    ways = {"built afresh": fresh, "kept, hashing": kept_hashing, "kept (reset)": kept}
    for job in jobs[:2]:                       # warm: imports, FMU validation, the kept systems
        for way in ways.values():
            way(job, folder / "warm.csv")
    cost = {name: [0.0, 0.0] for name in ways}
    for job in jobs:
        frames = []
        for name, way in ways.items():
            w0, c0 = time.perf_counter(), time.process_time()
            frames.append(way(job, folder / f"{name[0]}.csv"))
            cost[name][0] += time.perf_counter() - w0
            cost[name][1] += time.process_time() - c0
        if not all(f.equals(frames[0]) for f in frames) or (folder / "b.csv").read_bytes() != (folder / "k.csv").read_bytes():
            raise SystemExit(f"{job.key}: the kept run differs from the run built afresh")
    clear_cache()
    base = cost["built afresh"][1]
    print(f"{len(jobs)} robustness runs of {spec.name} ({jobs[0].stop:g} s each, CSV written); load average "
          f"{os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    print(f"{'run':<14} {'wall ms/run':>12} {'CPU ms/run':>11} {'CPU ratio':>10}")
    for name, (w, c) in cost.items():
        print(f"{name:<14} {1e3 * w / len(jobs):12.1f} {1e3 * c / len(jobs):11.1f} {c / base:10.2f}")


if __name__ == "__main__":
    main()
