"""`cosim plot`: signals of a result CSV against time, labelled with a scenario's units."""
from __future__ import annotations

import argparse
from pathlib import Path

from cosim.cli.options import output_file, shown


def register(sub: argparse._SubParsersAction) -> None:
    pl = sub.add_parser("plot", help="plot signals of a result CSV against time")
    pl.add_argument("csv", help="a result CSV of cosim run")
    pl.add_argument("signals", nargs="*",
                    help="column names (exact, such as m.y[0]) or shell patterns such as 'plant.*' (default: all)")
    pl.add_argument("-o", "--output", help="image file, any format matplotlib writes, by its suffix: .png, .svg, "
                                           ".pdf, ... (default: the CSV's name with .png)")
    pl.add_argument("--scenario", help="the scenario that wrote the CSV: its components' units label the axes "
                                       "and its discrete signals are drawn as steps (default: no units; Integer and "
                                       "Boolean columns as steps)")
    pl.add_argument("--overlay", action="store_true", help="every signal on one axis (default: one panel each)")
    pl.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    from cosim.studies.plots import check_image_path, plot_csv, scenario_signals

    output = output_file(args.output, suffix=".png") if args.output else None
    if output is not None:
        check_image_path(output)       # before the scenario is built for its units
    units, steps = scenario_signals(Path(args.scenario)) if args.scenario else (None, None)
    out = plot_csv(Path(args.csv), args.signals, output, units=units, overlay=args.overlay, steps=steps)
    print(f"wrote {shown(out)}")
    return 0
