"""Errors the engine reports to users: each carries a message that stands on its own, without a traceback."""
from __future__ import annotations

import difflib
from collections.abc import Iterable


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


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest candidate, or a list of what exists, or ''."""
    candidates = [str(c) for c in candidates]
    close = difflib.get_close_matches(str(name), candidates, n=3, cutoff=0.6)   # str: a number where a name belongs
    if close:
        return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
    if candidates and len(candidates) <= 12:
        return " (known: " + ", ".join(candidates) + ")"
    return ""
