"""What the sub-commands share: exit codes, output paths checked before anything runs, the kind of a TOML file,
`--set` options, progress bars only on a terminal."""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from cosim.core.errors import ConfigError

EXIT_FAILURE = 1     # a run failed (component error); rows computed so far are kept
EXIT_BAD_INPUT = 2   # a scenario, FMU or argument is wrong; nothing ran
EXIT_TIMEOUT = 124   # `cosim run --timeout`: the run reached its wall-clock limit; rows computed so far are kept


def shown(path: str | Path) -> str:
    """A path as the user should read it: 'scenarios/../results/x.csv' -> 'results/x.csv'."""
    return os.path.normpath(path)


def plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def progress(quiet: bool) -> bool:
    """A progress bar only on a terminal: in a log file its redraws are noise."""
    return not quiet and sys.stderr.isatty()


@contextlib.contextmanager
def bars_only_on_a_terminal():
    """Off a terminal, tqdm bars drawn by library code are disabled (TQDM_DISABLE); its other messages stay."""
    if sys.stderr.isatty() or "TQDM_DISABLE" in os.environ:
        yield
        return
    os.environ["TQDM_DISABLE"] = "1"
    try:
        yield
    finally:
        del os.environ["TQDM_DISABLE"]


def output_file(path: str | Path, option: str = "-o", suffix: str = "") -> Path:
    """Refuse an output file that names a folder or lies under a file, before anything runs."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{option} {shown(path)}: is a folder; give a file name in it, e.g. "
                          f"{shown(path / 'out')}{suffix}")
    _parent_not_a_file(path, option)
    _writable(path, option)
    return path


def _writable(path: Path, option: str) -> None:
    """Refuse, before anything runs, an output file that cannot be written (a read-only or virtual folder such as
    /proc, no permission): opening it for appending changes nothing; a file made by the probe is removed, its
    folder is made as the writer would."""
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)      # the writer makes it too
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise ConfigError(f"{option} {shown(path)}: cannot be written ({exc.strerror or exc}); choose a file in a "
                          "folder you can write to") from None
    if not existed:
        path.unlink(missing_ok=True)


def not_an_input(path: Path, inputs: list[Path], option: str = "-o", suffix: str = ".csv") -> Path:
    """Refuse an output file that is one of the command's inputs (the scenario, a config, an FMU, a data file, a
    module): writing there would destroy it."""
    target = path.resolve()
    for f in inputs:
        if Path(f).resolve() == target or target.exists() and Path(f).exists() and target.samefile(f):  # hard links
            raise ConfigError(f"{option} {shown(path)}: is an input file (it would be overwritten); give another "
                              "file name, e.g. " + shown(path.with_name(f"{path.stem}-out{suffix}")))
    return path


def output_dir(path: str | Path, option: str = "-o") -> Path:
    """Refuse an output folder that is an existing file or lies under one."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {shown(path)}: is a file; give a folder (it is created if missing)")
    _parent_not_a_file(path, option)
    return path


def _parent_not_a_file(path: Path, option: str) -> None:
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{option} {shown(path)}: {shown(parent)} is a file, not a folder")
            return


def expect_kind(path: str, command: str) -> None:
    """`cosim run` on a sweep file or `cosim sweep` on a scenario: say what the file is and which command runs it."""
    from cosim.core.tomlfile import read_toml

    if not path.lower().endswith(".toml") or not Path(path).is_file():
        return
    try:
        data = read_toml(Path(path))
    except ConfigError:
        return                       # the command's own loader reports it
    if command == "sweep" and "components" in data:
        raise ConfigError(f"{shown(path)}: is a scenario (it has [components]), not a sweep file; run it with: "
                          f"cosim run {path}")
    if command != "sweep" and "components" not in data and isinstance(data.get("scenario"), str):
        raise ConfigError(f"{shown(path)}: is a sweep file (it names a base scenario), not a scenario; run it "
                          f"with: cosim sweep {path}")


def overrides(pairs: list[str] | None, form: str = "component.variable=value") -> dict:
    """--set options: kept with their text for a scenario (its messages name the option), plain values else."""
    from cosim.formats.overrides import parse_set

    options = parse_set(pairs, form)
    return options if form == "component.variable=value" else {k: o.value for k, o in options.items()}


def overrides_from(args: argparse.Namespace) -> dict:
    """The scenario overrides of a command's repeatable `--set COMP.VAR=VALUE`."""
    return overrides(args.set)


def add_set(parser: argparse.ArgumentParser, help: str = "override a parameter (repeatable)") -> None:
    parser.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", help=help)


class Elapsed:
    """On a terminal, a line showing the seconds elapsed of a long call that reports no progress of its own."""

    def __init__(self, enabled: bool, label: str) -> None:
        import threading

        self.enabled, self.label, self.stop = enabled, label, threading.Event()
        self.thread = threading.Thread(target=self._tick, daemon=True)

    def _tick(self) -> None:
        import time

        t0 = time.monotonic()
        while not self.stop.wait(1.0):
            print(f"\r{self.label}: {time.monotonic() - t0:.0f} s", end="", file=sys.stderr, flush=True)
        print("\r\033[K", end="", file=sys.stderr, flush=True)

    def __enter__(self) -> "Elapsed":
        if self.enabled:
            self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.stop.set()
            self.thread.join()
