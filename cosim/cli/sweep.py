"""`cosim sweep`: a parameter sweep or Monte Carlo study of a scenario, on local processes or Dask."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from cosim.cli.options import EXIT_FAILURE, expect_kind, output_dir, bars_only_on_a_terminal


def register(sub: argparse._SubParsersAction) -> None:
    sw = sub.add_parser("sweep", help="run a parameter sweep or Monte Carlo study of a scenario")
    sw.add_argument("sweep", help="sweep file (TOML)")
    sw.add_argument("-o", "--output", help="output folder (default: the sweep's output, else results/sweeps/NAME)")
    sw.add_argument("--workers", type=int, help="local worker processes (default: one per CPU); 1: this process")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://host:8786")
    sw.add_argument("--retry-failed", action="store_true", help="run failed cases again (finished ones are skipped)")
    sw.add_argument("--timeout", type=float, metavar="SECONDS",
                    help="wall-clock limit of each run (default: the sweep's timeout, else none); a run past it is "
                         "stopped and recorded as 'timeout'")
    sw.add_argument("--keep-stale", action="store_true",
                    help="keep finished runs whose scenario, configs, FMUs or component sources changed since")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from cosim.studies.sweep import load_sweep, run_sweep

    expect_kind(args.sweep, "sweep")
    sweep = load_sweep(args.sweep)
    out = Path(args.output) if args.output else sweep.out_dir()
    if out is None:
        out = Path("results") / "sweeps" / Path(args.sweep).stem
    out = output_dir(out, "-o" if args.output else "output")
    workers = args.workers if args.workers is not None else max(1, min(len(sweep.design()), os.cpu_count() or 1))
    with bars_only_on_a_terminal():   # the bar's redraws would fill a log; "N runs already finished" stays
        summary = run_sweep(sweep, out_dir=out, workers=workers, scheduler=args.scheduler,
                            progress=not args.quiet, retry_failed=args.retry_failed, timeout=args.timeout,
                            keep_stale=args.keep_stale)
    failed = summary[summary["status"] != "ok"]
    where = args.scheduler or f"{workers} local worker{'s' if workers > 1 else ''}"
    stale = f", {summary.attrs['stale']} stale reran" if summary.attrs.get("stale") else ""
    print(f"{Path(args.sweep).name}: {len(summary)} runs ({len(summary) - len(failed)} ok, {len(failed)} failed"
          f"{stale}) on {where} -> {out / 'summary.csv'}")
    for _, row in failed.head(5).iterrows():
        print(f"  case {row['case']} {row['status']}: {row['error']}")
        if args.debug and row["case"] in summary.attrs.get("tracebacks", {}):
            print(summary.attrs["tracebacks"][row["case"]].rstrip(), file=sys.stderr)
    if len(failed) > 5:
        print(f"  ... and {len(failed) - 5} more (column 'error' of the summary)")
    return EXIT_FAILURE if len(failed) == len(summary) and len(summary) else 0
