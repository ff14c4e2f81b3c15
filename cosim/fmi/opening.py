"""Opening an FMU: the right component for what it offers and what the scenario asks (co-simulation or model
exchange), and the checks that tell which interfaces an FMU has.

A new FMU interface is a component module in cosim/fmi/ plus a branch in `open_fmu`.
"""
from __future__ import annotations

import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, did_you_mean
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.model_description import interfaces, unsupported_interface  # noqa: F401 (part of this module's API)
from cosim.fmi.model_exchange import DEFAULT_RTOL, MEComponent  # noqa: F401


def model_exchange_only(path: str | Path) -> bool:
    """Whether the FMU at `path` offers model exchange but not co-simulation."""
    import fmpy

    from cosim.fmi.archive import check_container

    check_container(path)          # never read a FIFO, a device or a zip bomb
    md = fmpy.read_model_description(str(path), validate=False)
    return md.coSimulation is None and md.modelExchange is not None


INTERFACES = ("auto", "co-simulation", "model-exchange", "scheduled-execution")


def scheduled_execution_only(path: str | Path) -> bool:
    """Whether the FMU at `path` offers FMI 3.0 scheduled execution and neither co-simulation nor model exchange."""
    import fmpy

    from cosim.fmi.archive import check_container

    check_container(path)
    md = fmpy.read_model_description(str(path), validate=False)
    return md.coSimulation is None and md.modelExchange is None and getattr(md, "scheduledExecution", None) is not None


def open_fmu(name: str, path: str | Path, interface: str = "auto", validate: bool = True,
             solver: Mapping[str, Any] | None = None) -> FMUComponent:
    """The FMU at `path` as a component: co-simulation when it has it (or is asked to), else model exchange.

    `solver` (method, rtol, atol, max_step, event_tolerance, jacobian) configures the model-exchange integrator.
    """
    import fmpy

    if interface not in INTERFACES:
        raise ConfigError(f"component {name!r}: interface {interface!r} is not one of {INTERFACES}"
                          f"{did_you_mean(interface, INTERFACES)}")
    use_me = interface == "model-exchange"
    if interface == "auto" and Path(path).is_file() and zipfile.is_zipfile(path):
        try:
            use_me = model_exchange_only(path)
            interface = "scheduled-execution" if scheduled_execution_only(path) else interface
        except Exception:
            use_me = False
    if interface == "scheduled-execution":
        from cosim.fmi.scheduled_execution import SEComponent

        if solver:
            raise ConfigError(f"component {name!r}: 'solver' only applies to model-exchange FMUs, not to scheduled "
                              "execution")
        return SEComponent(name, path, validate=validate)
    if interface == "co-simulation" or not use_me:
        if solver:
            md = fmpy.read_model_description(str(path), validate=False) if Path(path).is_file() else None
            if md is not None and md.coSimulation is not None:
                raise ConfigError(f"component {name!r}: 'solver' only applies to model-exchange FMUs; this one runs "
                                  "as co-simulation (set interface = \"model-exchange\" to integrate it here)")
        return FMUComponent(name, path, validate=validate)
    return MEComponent(name, path, validate=validate, **me_options(name, solver))


SOLVER_KEYS = ("method", "rtol", "atol", "max_step", "event_tolerance", "jacobian")


def me_options(name: str, solver: Mapping[str, Any] | None) -> dict[str, Any]:
    """A scenario's `solver` table as MEComponent's keyword arguments (method -> solver); unknown keys are an
    error naming them."""
    options = dict(solver or {})
    unknown = set(options) - set(SOLVER_KEYS)
    if unknown:
        raise ConfigError(f"component {name!r}: solver: unknown key {sorted(unknown)[0]!r} "
                          f"(known: {', '.join(SOLVER_KEYS)})")
    if "method" in options:
        options["solver"] = options.pop("method")
    return options
