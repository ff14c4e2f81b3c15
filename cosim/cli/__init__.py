"""The `cosim` command. Each engine sub-command is a module of this package with a `register(sub)` function (run
and validate, inspect, graph, plot, sweep, export-ssp and export-fmu); other packages add theirs through the
entry-point group `cosim.commands` (cosim.cli.plugins), as this repository's `build-fmus` and `report` do."""
from __future__ import annotations

import argparse
import os
import sys
import traceback

from cosim.cli import export, graph, inspection, plot, plugins, run, sweep
from cosim.cli.options import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_TIMEOUT
from cosim.core import interrupts
from cosim.core.errors import ComponentError, ConfigError, CosimError, OutputError

__all__ = ["main", "build_parser", "EXIT_FAILURE", "EXIT_BAD_INPUT", "EXIT_TIMEOUT"]

COMMANDS = (run, inspection, graph, plot, sweep, export)    # in the order `cosim --help` lists them


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("exo-cosim")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Fixed-step co-simulation of FMUs and Python components.")
    p.add_argument("--debug", action="store_true",
                   help="show tracebacks, and run the readable (interpreted) step (also after the sub-command)")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    plugins.register_all(sub)
    for command in sub.choices.values():       # `cosim run X --debug` as well as `cosim --debug run X`
        if "--debug" not in command._option_string_actions:
            command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    return p


def main(argv: list[str] | None = None) -> int:
    with interrupts.handled(end_stuck=True):   # SIGTERM and SIGHUP end a command as Ctrl-C does
        try:
            argv = run.real_time_spelling(sys.argv[1:] if argv is None else list(argv))
            args = build_parser().parse_args(argv)
        except KeyboardInterrupt as exc:
            return _interrupted(exc)
        return _command(args)


def _command(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except ConfigError as exc:
        return _error(args, exc, EXIT_BAD_INPUT)
    except CosimError as exc:
        failed = isinstance(exc, (ComponentError, OutputError))
        return _error(args, exc, EXIT_FAILURE if failed else EXIT_BAD_INPUT)
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    except BrokenPipeError:   # the reader of our output went away (`cosim inspect X | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:
        if args.debug:
            traceback.print_exc()
        print(f"error: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback; "
              "please report it)", file=sys.stderr)
        return EXIT_FAILURE


def _interrupted(exc: KeyboardInterrupt) -> int:
    print(str(exc) or "interrupted", file=sys.stderr)
    return interrupts.exit_code(exc)


def _error(args: argparse.Namespace, exc: CosimError, code: int) -> int:
    if args.debug:
        traceback.print_exc()
    print(f"error: {exc}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
