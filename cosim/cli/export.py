"""`cosim export-ssp` and `cosim export-fmu`: a scenario as an SSP package, a Python component as an FMU."""
from __future__ import annotations

import argparse
from pathlib import Path

from cosim.cli.options import not_an_input, output_file, add_set, overrides, overrides_from, plural, shown


def register(sub: argparse._SubParsersAction) -> None:
    es = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 package (.ssp) with its FMUs")
    es.add_argument("scenario", help="scenario file (.toml)")
    es.add_argument("-o", "--output", required=True, help="the .ssp file to write")
    add_set(es)
    es.add_argument("--ssv", action="store_true", help="parameter values in .ssv files instead of inline")
    es.add_argument("--python-fmus", action="store_true",
                    help="export the Python components as FMI 2.0 FMUs (PythonFMU) into the package")
    es.set_defaults(func=cmd_export_ssp)

    ef = sub.add_parser("export-fmu", help="export a Python component as an FMI 2.0 co-simulation FMU (PythonFMU)")
    ef.add_argument("component", help="package.module:ClassName (importable from the current folder or the Python "
                    "path), e.g. components.smc:SlidingModeController, or path/to/file.py:ClassName")
    ef.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    ef.add_argument("--set", action="append", metavar="PARAM=VALUE", help="start value of a parameter (repeatable)")
    ef.set_defaults(func=cmd_export_fmu)


def cmd_export_ssp(args: argparse.Namespace) -> int:
    from cosim.formats.load import load
    from cosim.formats.ssp_export import export_ssp

    sc = load(args.scenario, overrides=overrides_from(args))
    target = not_an_input(output_file(args.output, suffix=".ssp"), sc.input_files(), suffix=".ssp")
    out = export_ssp(sc, target, parameter_values="ssv" if args.ssv else "inline",
                     python_fmus=args.python_fmus)
    print(f"wrote {shown(out)} ({plural(len(sc.components), 'component')}, "
          f"{plural(len(sc.connections), 'connection')})")
    return 0


def cmd_export_fmu(args: argparse.Namespace) -> int:
    from cosim.formats.fmu_export import export_component

    module = args.component.partition(":")[0]
    target = not_an_input(output_file(args.output, suffix=".fmu"), [Path(module)] if module.endswith(".py") else [],
                           suffix=".fmu")
    out = export_component(args.component, target,
                           parameters=overrides(args.set, "param=value"))
    print(f"wrote {out}")
    return 0
