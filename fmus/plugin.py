"""This repository's FMUs plugged into the engine: the `builtin:` resolver and the `cosim build-fmus` command.

Both are registered as entry points in pyproject.toml (groups `cosim.fmu_resolvers` and
`cosim.commands`), so the engine (cosim/) never imports this package.
"""
from __future__ import annotations

import argparse
from pathlib import Path

FMI_VERSIONS = ("2.0", "3.0")


def resolve_builtin(name: str, fmi_version: str = "2.0") -> Path:
    """`builtin:NAME`: the built-in model NAME as an FMU, built (and cached) on first use."""
    from fmus.build import builtin_fmu

    return builtin_fmu(name, fmi_version)


def register_build_fmus(sub: argparse._SubParsersAction) -> None:
    """Add `cosim build-fmus` to the cosim command's sub-commands."""
    b = sub.add_parser("build-fmus", help="build the built-in FMUs from their C sources")
    b.add_argument("--fmi-version", action="append", choices=list(FMI_VERSIONS), help="default: both (repeatable)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date (default: only what changed)")
    b.set_defaults(func=build_fmus)


def build_fmus(args: argparse.Namespace) -> int:
    """Build every built-in model and the renamed demo plant (scenarios/external_plant.toml) for each version."""
    from fmus.build import build_all
    from fmus.renamed import external_servo_fmu

    versions = args.fmi_version or list(FMI_VERSIONS)
    for path in build_all(fmi_versions=tuple(versions), force=args.force):
        print(path)
    for version in versions:
        print(external_servo_fmu(version))
    return 0
