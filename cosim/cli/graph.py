"""`cosim graph`: a scenario's system drawn: components, connections, loops, stepping order."""
from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    g = sub.add_parser("graph", help="draw a scenario's system: components, connections, loops, stepping order")
    g.add_argument("scenario", help="scenario file (TOML) or SSP package")
    g.add_argument("-o", "--output", required=True,
                   help="picture to write: .png, .svg or .pdf (drawn with matplotlib) or .dot (Graphviz text)")
    g.set_defaults(func=cmd_graph)


def cmd_graph(args: argparse.Namespace) -> int:
    from cosim.cli.options import output_file
    from cosim.formats.diagram import scenario_picture

    print(f"wrote {scenario_picture(args.scenario, output_file(Path(args.output), suffix='.png'))}")
    return 0
