"""Errors the engine reports to users: each carries a message that stands on its own, without a traceback."""
from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path


class CosimError(Exception):
    """Base of every error the CLI prints as a plain message (the traceback only with --debug)."""


class ConfigError(CosimError):
    """A scenario, component config or connection is wrong; raised before anything runs."""


class BuildError(CosimError):
    """An FMU could not be built from its sources (no compiler, compile error)."""


class FMUError(CosimError):
    """An FMU archive cannot be loaded (not a zip, bad modelDescription, missing binary)."""


class ComponentError(CosimError):
    """A component failed while running: FMU status error, exception, NaN or Inf output."""

    def __init__(self, message: str, component: str | None = None, time: float | None = None) -> None:
        super().__init__(message)
        self.component = component
        self.time = time


class OutputError(CosimError):
    """Results could not be written (disk full, file size limit): the run failed, what was written is whole."""

    def __init__(self, message: str, path: object = None) -> None:
        super().__init__(message)
        self.path = path


class SimulationTerminated(CosimError):
    """A component asked to end the simulation (FMI terminateSimulation): a normal end of the run, not a failure.

    `time` is when the component stopped (FMI lastSuccessfulTime), or None when it did not say.
    """

    def __init__(self, message: str, component: str | None = None, time: float | None = None) -> None:
        super().__init__(message)
        self.component = component
        self.time = time


def locate(exc: Exception, time: float, detail: str) -> None:
    """Add where a run failed to `exc` (a ComponentError or RunTimeout without a time): 'at t = ... s (detail)',
    or only '(detail)' when its own words already say at which t (no doubled 'at t ='). What an FMU logged
    (after 'FMU log:') is the FMU's text, not a location: the master's time is added to it."""
    exc.time = time
    text = str(exc.args[0]) if exc.args else ""
    said = " at t = " in text.split("FMU log:", 1)[0]
    exc.args = (f"{text} ({detail})" if said else f"{text} at t = {time:.6g} s ({detail})",)


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest candidates (one that differs only in case alone), or a list of what
    exists, or ''."""
    candidates = [str(c) for c in candidates]
    same = [c for c in candidates if c.lower() == str(name).lower()]   # str: a number where a name belongs
    close = same or difflib.get_close_matches(str(name), candidates, n=3, cutoff=0.6)   # 'F_l': 'F_L' alone
    if close:
        return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
    if candidates and len(candidates) <= 12:
        return " (known: " + ", ".join(candidates) + ")"
    return ""


def nearby_files(path: str | Path, suffixes: Iterable[str] = ()) -> str:
    """' (did you mean ...?)' over the files next to a missing `path` (with one of `suffixes`, else any), or ''."""
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():
        return ""
    wanted = {s.lower() for s in suffixes}
    names = {f.stem: f.name for f in folder.iterdir() if f.is_file() and (not wanted or f.suffix.lower() in wanted)}
    close = [names[n] for n in difflib.get_close_matches(path.stem, names, n=3, cutoff=0.6)]
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(str(folder / c)) for c in close) + "?)"
