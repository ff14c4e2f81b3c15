"""One entry point for every scenario format: `load(path)` reads a TOML scenario or an SSP package.

A new format is a reader module in cosim/formats/ that returns a Scenario, plus one line here.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.files import special_file
from cosim.fmi.resolvers import is_reference, resolve_fmu
from cosim.formats.fmu_scenario import is_fmu, load_fmu
from cosim.formats.scenario import Scenario
from cosim.formats.toml_scenario import load_toml


def load(path: str | Path, overrides: dict[str, Any] | None = None, stop_time: float | None = None,
         isolate: bool | None = None, compiled: bool | None = None) -> Scenario:
    """The scenario at `path`: an .ssp package, an .ssd file or a folder holding SystemStructure.ssd (SSP 1.0), an
    .fmu alone on its DefaultExperiment (cosim.formats.fmu_scenario; also PREFIX:NAME such as builtin:shank, the
    FMI 2.0 build), else a TOML scenario file. `overrides` maps 'component.variable' to a value (--set);
    `stop_time` replaces the file's stop time; `isolate` = True runs every FMU in its own process; `compiled` =
    True or False runs that variant of every Python component that has one (cosim.formats.variants; packages
    and FMUs hold no Python component)."""
    if is_reference(path) and not Path(path).exists():      # builtin:shank, as cosim inspect takes it
        path = resolve_fmu(path, "2.0", Path("."))
    kind = special_file(path)
    if kind:       # reading it could block or never end
        raise ConfigError(f"{str(path)!r} is {kind}, not a regular file; give a scenario file (.toml, .ssp, .fmu)")
    if is_fmu(path):
        return load_fmu(path, overrides=overrides, stop_time=stop_time, isolate=isolate)
    if is_ssp(path):
        from cosim.formats.ssp_import import load_ssp   # here: a TOML scenario loads no SSP reader and writer

        return load_ssp(path, overrides=overrides, stop_time=stop_time, isolate=isolate)
    return load_toml(path, overrides=overrides, stop_time=stop_time, isolate=isolate, compiled=compiled)


def is_ssp(path: str | Path) -> bool:
    """Whether `path` names an SSP package, an .ssd file or a folder holding SystemStructure.ssd."""
    p = Path(path)
    return p.suffix.lower() in (".ssp", ".ssd") or (p.is_dir() and (p / "SystemStructure.ssd").is_file())


load_scenario = load
