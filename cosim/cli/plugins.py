"""Sub-commands from other packages: each entry point of the group `cosim.commands` is a `register(sub)` function
(this repository's `build-fmus` and `report`, declared in pyproject.toml), so the engine imports no application."""
from __future__ import annotations

import argparse
import sys

ENTRY_POINT_GROUP = "cosim.commands"


def register_all(sub: argparse._SubParsersAction) -> list[str]:
    """Add every installed plug-in command; return their names. A plug-in that cannot be loaded, or whose name an
    engine command already has, is skipped with a note on stderr, so that it cannot break the other commands."""
    from importlib.metadata import entry_points

    added = []
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if ep.name in sub.choices:
            print(f"note: plug-in command {ep.name!r} ({ep.value}) is skipped: cosim has a command of that name",
                  file=sys.stderr)
            continue
        try:
            ep.load()(sub)
        except Exception as exc:
            print(f"note: plug-in command {ep.name!r} ({ep.value}) cannot be loaded: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
            continue
        added.append(ep.name)
    return added
