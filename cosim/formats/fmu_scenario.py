"""One FMU where a scenario goes (`cosim run model.fmu`): the FMU alone on its DefaultExperiment, as `fmpy simulate`
and fmusim run it.

The component is named after the file (BouncingBall.fmu -> BouncingBall, so columns and --set read
BouncingBall.h). The experiment: start and stop from the DefaultExperiment (else 0 and start + 1 s, FMPy's
defaults); the communication step from its stepSize, else the FMI 3.0 fixedInternalStepSize, else FMPy's automatic
interval (a round number giving 500 to 1000 steps). Each value not given by the FMU is chosen with a note.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.experiment import Experiment
from cosim.fmi.archive import check_archive
from cosim.formats.overrides import apply_overrides
from cosim.formats.scenario import ComponentSpec, OutputSpec, Scenario, check_stop_time, isolate_if_possible


def is_fmu(path: str | Path) -> bool:
    return Path(path).suffix.lower() == ".fmu"


def automatic_step(span: float) -> float:
    """FMPy's auto_interval: a round step that divides `span` into 500 to 1000 steps (e.g. 1 s -> 1 ms)."""
    h = 10 ** (round(math.log10(span)) - 3)
    n = span / h
    for limit, factor in ((2500, 5), (2000, 4), (1000, 2)):
        if n >= limit:
            return h * factor
    for limit, factor in ((200, 5), (250, 4), (500, 2)):
        if n <= limit:
            return h / factor
    return h


def load_fmu(path: str | Path, overrides: dict[str, Any] | None = None, stop_time: float | None = None,
             isolate: bool | None = None) -> Scenario:
    """The FMU at `path` as a one-component scenario on its DefaultExperiment (the module docstring)."""
    import fmpy

    path = Path(path)
    check_archive(path)
    md = fmpy.read_model_description(str(path), validate=False)
    name = re.sub(r"\W", "_", path.stem) or "fmu"
    spec = ComponentSpec(name=name, fmu=str(path.resolve()), base_dir=path.parent, where=str(path))
    notes = isolate_if_possible(spec) if isolate else []
    experiment = _experiment(path, md, stop_time, notes)
    components = {name: spec}
    apply_overrides(components, overrides)
    return Scenario(path=path, experiment=experiment, components=components, connections=[],
                    output=OutputSpec(), events=[], order=[], notes=notes)


def _experiment(path: Path, md: Any, stop_time: float | None, notes: list[str]) -> Experiment:
    de = md.defaultExperiment
    given = {k: float(v) for k, v in (("start", getattr(de, "startTime", None)), ("stop", getattr(de, "stopTime", None)),
                                       ("step", getattr(de, "stepSize", None))) if v not in (None, "")}
    start = given.get("start", 0.0)
    if stop_time is not None:
        check_stop_time(stop_time, start, None)
        stop = float(stop_time)
    else:
        stop = given.get("stop", start + 1.0)
        if "stop" not in given:
            notes.append(f"stop = {stop:g} s: the FMU's DefaultExperiment gives no stopTime (FMPy's default: start "
                         "+ 1 s; --stop-time sets another)")
    step = given.get("step")
    fixed = getattr(md.coSimulation, "fixedInternalStepSize", None) if md.coSimulation is not None else None
    if step is None and fixed not in (None, ""):
        step = float(fixed)
        notes.append(f"step = {step:g} s: the FMU's fixedInternalStepSize (its DefaultExperiment gives no stepSize)")
    elif step is None:
        step = automatic_step(stop - start)
        notes.append(f"step = {step:g} s: the FMU declares no DefaultExperiment stepSize and no fixedInternalStepSize; "
                     "chosen as FMPy does (a round step giving 500 to 1000 steps); a scenario file chooses another")
    experiment = Experiment(start=start, stop=stop, step=step)
    if stop_time is not None:
        check_stop_time(stop_time, start, step)
    try:
        experiment.check(f"{path}: DefaultExperiment: ")
    except ConfigError as exc:
        raise ConfigError(f"{exc} (with --stop-time, or in a scenario file)") from None
    return experiment
