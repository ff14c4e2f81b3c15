"""`cosim report`: the paper report as a sub-command, plugged in through the entry point `cosim.commands`.

Outside the exo.report package so that registering the command (which every `cosim` call does, `--version` too)
loads none of the report's modules (numpy, the engine, the figures): `run_report` imports them when it runs."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_REPORT_SPEC = Path(__file__).resolve().parents[1] / "scenarios" / "paper_report.toml"


def register(sub: argparse._SubParsersAction) -> None:
    """Add `cosim report [spec] -o DIR --quick --scheduler ADDRESS --resume` to the cosim command."""
    rep = sub.add_parser("report", help="run the paper's scenarios and write tables and figures")
    rep.add_argument("spec", nargs="?", help="report spec (TOML) (default: the repository's "
                                             "scenarios/paper_report.toml, wherever the command runs)")
    rep.add_argument("-o", "--output", default="report", help="output folder (default: report)")
    rep.add_argument("--quick", action="store_true", help="short runs and a tiny tuning budget: a preview in seconds")
    rep.add_argument("--quiet", action="store_true", help="no progress messages")
    rep.add_argument("--scheduler", help="Dask scheduler address for the tuning and judging sweeps "
                                          "(default: local worker processes)")
    rep.add_argument("--resume", action="store_true",
                     help="keep the tuning journals in the output folder and run only what they lack")
    rep.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    from cosim.cli.options import Elapsed, output_dir, progress, shown
    from cosim.core.errors import ConfigError
    from exo.report import make_report

    spec = Path(args.spec) if args.spec else DEFAULT_REPORT_SPEC
    if not spec.is_file():
        raise ConfigError(f"report spec not found: {shown(spec)!r}" + (
            "" if args.spec else " (the default spec ships with the repository's scenarios/; give a spec path)"))
    out = output_dir(args.output)
    if not args.quiet:
        print(f"report: running the scenarios of {shown(spec)}{' (quick)' if args.quick else ''} into "
              f"{shown(out)}; this takes {'seconds' if args.quick else 'a few minutes'} ...",
              file=sys.stderr)
    with Elapsed(enabled=progress(args.quiet), label="report"):
        md = make_report(spec, out, quick=args.quick, scheduler=args.scheduler, resume=args.resume)
    print(f"report: {shown(md)}")
    return 0
