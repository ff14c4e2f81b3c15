"""Co-simulation FMUs (FMI 2.0 and 3.0) as components, loaded, validated and driven through fmpy.

This module holds the lifecycle, get/set, state and errors; the model description's translation is
cosim.fmi.model_description, the log callbacks cosim.fmi.fmu_log, and the fast paths (readers, writers,
the stepper as C calls) cosim.fmi.fast_calls.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.core.component import Component
from cosim.core.errors import ComponentError, ConfigError, FMUError, SimulationTerminated
from cosim.core.variables import TYPES, Variable, convert
from cosim.fmi import archive, call_log, pythonfmu_teardown
from cosim.fmi.event_mode import EventMode
from cosim.fmi.fast_calls import ZERO, FastPaths
from cosim.fmi.fmpy_classes import quick
from cosim.fmi.fmu_log import fmi2_callbacks, fmi3_logger, status_name
from cosim.fmi.model_description import (capabilities, declared_range, read_clocks, read_description,
                                         read_variables, unsupported_interface, validation_problems)


class FMUComponent(EventMode, FastPaths, Component):
    """A co-simulation FMU (model-exchange ones: cosim.fmi.model_exchange.MEComponent).

    Parameters and start values given at construction are applied before initialisation; every resource
    (extracted folder, library, instance) is released by ``free``."""

    interface = "co-simulation"
    can_reset = True           # fmi2Reset and fmi3Reset are in every FMU's API; one that fails is built again

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, logging: bool = False) -> None:
        self.name = name
        self.path = Path(path)
        self._fmu = None
        self._unzipdir: str | None = None
        self._log: deque[str] = deque(maxlen=20)
        self._warnings: list = [0, ""]    # how many Warning messages the FMU logged, and the last one
        self._logging = logging
        archive.check_archive(self.path, name)
        try:
            md = read_description(self.path)
        except Exception as exc:
            raise FMUError(f"component {name!r}: cannot read modelDescription.xml of {str(self.path)!r}: {exc}") from None
        iface = {"co-simulation": md.coSimulation, "model-exchange": md.modelExchange,
                 "scheduled-execution": getattr(md, "scheduledExecution", None)}[self.interface]
        if iface is None:
            raise FMUError(self._missing_interface(md))
        if validate:
            problems = validation_problems(self.path)
            if problems:
                raise FMUError(f"component {name!r}: FMU {str(self.path)!r} fails validation:\n  - "
                               + "\n  - ".join(problems))
        self.model_description = md
        self.fmi_version = md.fmiVersion
        self.is_fmi3 = md.fmiVersion.startswith("3")
        self._interface = iface
        self.capabilities = capabilities(md, self.interface)
        self._variables = read_variables(md, self.is_fmi3)
        read_clocks(self.path, self._variables)
        self._sizes: dict[int, int] = {}     # structural parameters set by the user: vr -> value (array sizes)
        self._arrays: dict[int, list] = {}   # vr -> every element's value as last set (start values at first)
        self._reset_arrays()
        self._pending: dict[str, Any] = {}
        if parameters:
            self.set(parameters)

    def _missing_interface(self, md: Any) -> str:
        if md.coSimulation is None and md.modelExchange is None:
            return unsupported_interface(self.name, self.path, md)
        return (f"component {self.name!r}: FMU {str(self.path)!r} offers model exchange only; load it with "
                "interface = \"model-exchange\" (or \"auto\") to run it through an integrator")

    def _fmpy_class(self) -> type:
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave if self.is_fmi3 else FMU2Slave

    @property
    def variables(self) -> dict[str, Variable]:
        return self._variables

    # lifecycle -----------------------------------------------------------------------------------
    def instantiate(self) -> None:
        md = self.model_description
        identifier = self._interface.modelIdentifier
        archive.check_binary(self.path, md.fmiVersion, identifier, self.name)
        self._reset_arrays()
        self._unzipdir = archive.extract(self.path, self.name, (md.fmiVersion, identifier))
        try:
            guid = md.instantiationToken if self.is_fmi3 else md.guid
            try:
                self._fmu = quick(self._fmpy_class())(guid=guid, unzipDirectory=self._unzipdir,
                                                      modelIdentifier=identifier, instanceName=self.name)
            except Exception as exc:
                binaries = sorted(p.name for p in Path(self._unzipdir, "binaries").glob("*")) \
                    if Path(self._unzipdir, "binaries").is_dir() else []
                raise FMUError(f"component {self.name!r}: cannot load the binary of {str(self.path)!r} for this "
                               f"platform ({exc}); the FMU has binaries for: {', '.join(binaries) or 'none'}") from None
            self.call_log = call_log.active()
            if self.call_log is not None:
                self.call_log.watch(self._fmu, self.name)
            self._instantiate_instance()
        except BaseException:
            self.free()
            raise
        self.dll = self._fmu.dll
        self.instance = self._fmu.component

    def _instantiate_instance(self) -> None:
        if self.is_fmi3:
            log = fmi3_logger(self.log_message)
            try:
                self._fmu.instantiate(loggingOn=self._logging, logMessage=log, **self._instantiate_arguments())
            except Exception as exc:
                raise FMUError(f"component {self.name!r}: fmi3InstantiateCoSimulation failed ({exc}); "
                               f"FMU log: {self.log_tail()}") from None
        else:
            cb = fmi2_callbacks(self)
            self._callbacks = cb
            try:
                self._fmu.instantiate(callbacks=cb, loggingOn=self._logging)
            except Exception as exc:
                raise FMUError(f"component {self.name!r}: fmi2Instantiate failed ({exc}); "
                               f"FMU log: {self.log_tail()}") from None

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._start_time, self._stop_time = start_time, stop_time
        if not self.is_fmi3:
            self._call("setupExperiment", startTime=start_time, stopTime=stop_time)

    def _apply_pending(self) -> None:
        """Values set before instantiation: FMI 3.0 structural parameters first, in configuration mode
        (enterConfigurationMode / exitConfigurationMode), then the others in the instantiated state."""
        pending, self._pending = self._pending, {}
        structural = {n: v for n, v in pending.items() if self.variable(n).causality == "structuralParameter"}
        if structural and self.is_fmi3:
            self._call("enterConfigurationMode")
            self._apply(structural)
            self._call("exitConfigurationMode")
            pending = {n: v for n, v in pending.items() if n not in structural}
        if pending:
            self._apply(pending)

    def enter_initialization(self) -> None:
        self._apply_pending()
        if self.is_fmi3:
            self._call("enterInitializationMode", startTime=self._start_time, stopTime=self._stop_time)
        else:
            self._call("enterInitializationMode")

    def do_step(self, t: float, h: float) -> None:
        if self._fmu is None:
            raise ComponentError(f"component {self.name!r} is not instantiated", component=self.name)
        self.stepper()(t, h)

    def terminate(self) -> None:
        if self._fmu is not None and self._fmu.component:
            self._call("terminate")

    def free(self) -> None:
        fmu, self._fmu = getattr(self, "_fmu", None), None
        if fmu is not None:
            try:
                if fmu.component:
                    (fmu.fmi3FreeInstance if self.is_fmi3 else fmu.fmi2FreeInstance)(fmu.component)
                    pythonfmu_teardown.release_python_state(fmu.dll)
                fmu.freeLibrary()
            except Exception:
                pass
        if getattr(self, "_unzipdir", None) is not None:
            archive.remove(self._unzipdir)
            self._unzipdir = None

    def __del__(self) -> None:
        self.free()

    def log_message(self, status: int, text: str) -> None:
        """A message the FMU logged (cosim.fmi.fmu_log routes it here): kept for log_tail, warnings counted."""
        self._log.append(text)
        if status == 1:
            self._warnings[:] = [self._warnings[0] + 1, text]

    def warnings_note(self) -> str | None:
        """A one-line summary of the warnings the FMU logged during the run, or None if there were none."""
        count, last = self._warnings
        if not count:
            return None
        return (f"component {self.name!r} logged {count} warning{'s' if count > 1 else ''}; the last: {last}")

    def log_tail(self) -> str:
        """The FMU's most recent log messages, for error reports."""
        return " | ".join(self._log) if self._log else "(no messages)"

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        if self._fmu is None:
            raise ComponentError(f"component {self.name!r} is not instantiated", component=self.name)
        try:
            return getattr(self._fmu, method)(*args, **kwargs)
        except Exception as exc:
            raise self.call_failed(method, exc) from None

    # values: slow path ---------------------------------------------------------------------------
    def _reset_arrays(self) -> None:
        """Back to the start values (in place: writers hold these lists)."""
        for var in self._variables.values():
            if "size" in var.extra:
                values = self._arrays.setdefault(var.vr, [None] * var.extra["size"])
                values[var.extra["element"]] = ZERO[var.kind] if var.start is None else var.start

    @staticmethod
    def _offsets(vars_: Sequence[Variable]) -> tuple[dict[int, int], int]:
        """Each distinct value reference's offset in one get/set of all of them (arrays whole), and the total."""
        offsets: dict[int, int] = {}
        total = 0
        for v in vars_:
            if v.vr not in offsets:
                offsets[v.vr] = total
                total += v.extra.get("size", 1)
        return offsets, total

    def _by_type(self, names: Sequence[str]) -> dict[str, list[Variable]]:
        groups: dict[str, list[Variable]] = {}
        for n in names:
            var = self.variable(n)
            groups.setdefault(var.type, []).append(var)
        return groups

    def _function(self, verb: str, type_: str) -> str:
        """The fmpy method that gets or sets variables of `type_` (getInt64 for an FMI 3.0 Enumeration)."""
        info = TYPES[type_]
        suffix = info.call3 if self.is_fmi3 else info.call2
        if suffix is None or info.kind == "clock":
            raise ConfigError(f"component {self.name!r}: {type_} variables are not supported "
                              f"{'in FMI 2.0' if suffix is None else 'by this master (clocks need event mode)'}")
        return verb + suffix

    @staticmethod
    def _normalised(kind: str, values: Sequence[Any]) -> list:
        """Values as the master hands them on: str for String (FMI 2.0 gives bytes), bool for Boolean."""
        if kind == "string":
            return [v.decode("utf-8", "replace") if isinstance(v, bytes) else v for v in values]
        if kind == "boolean":
            return [bool(v) for v in values]
        return list(values)

    def get(self, names: Sequence[str]) -> list:
        values: dict[str, Any] = {}
        for key, vars_ in self._by_type(names).items():
            vrs = [v.vr for v in vars_]
            fn = self._function("get", key)
            if any("size" in v.extra for v in vars_):
                offsets, total = self._offsets(vars_)
                got = self._call(fn, list(offsets), total)
                for v in vars_:
                    values[v.name] = got[offsets[v.vr] + v.extra.get("element", 0)]
                continue
            got = self._normalised(TYPES[key].kind, self._call(fn, vrs))
            for v, x in zip(vars_, got):
                values[v.name] = x
        return [values[n] for n in names]

    def set(self, values: Mapping[str, Any]) -> None:
        structural = {n: v for n, v in values.items() if self.variable(n).causality == "structuralParameter"}
        if structural:
            self._resize(structural)
        for n in values:
            if self.variable(n).variability == "constant":
                raise ConfigError(f"component {self.name!r}: {n!r} is a constant and cannot be set")
        converted = {}
        for n, v in values.items():
            var = self.variable(n)
            self._function("set", var.type)
            converted[n] = convert(v, var, bounds=False)
        if self._fmu is None:
            self._pending.update(converted)
        else:
            self._apply(converted)

    def _resize(self, values: Mapping[str, Any]) -> None:
        """Structural parameters are set before the run only (in configuration mode, FMI 3.0); the arrays
        they size get their new number of elements at once, so names such as y[4] exist from here on."""
        for n, value in values.items():
            var = self.variable(n)
            if self._fmu is not None:
                raise ConfigError(f"component {self.name!r}: {n!r} is a structural parameter: it can only be set "
                                  "before the run (it is set in configuration mode, before initialisation)")
            if var.variability not in ("fixed", "tunable"):
                raise ConfigError(f"component {self.name!r}: structural parameter {n!r} is {var.variability} "
                                  "and cannot be set")
            low, high = declared_range(self.path, var)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) \
                    or not low <= value <= high:
                raise ConfigError(f"component {self.name!r}: structural parameter {n!r} = {value!r} must be a whole "
                                  f"number in [{low:g}, {high:g}]")
            self._sizes[var.vr] = int(value)
        self._variables = read_variables(self.model_description, self.is_fmi3, self._sizes)
        self._arrays = {}
        self._reset_arrays()
        self._pending = {n: v for n, v in self._pending.items() if n in self._variables}

    def _apply(self, values: Mapping[str, Any]) -> None:
        for key, vars_ in self._by_type(list(values)).items():
            fn = self._function("set", key)
            if any("size" in v.extra for v in vars_):
                self._apply_arrays(fn, vars_, values)
                continue
            self._call(fn, [v.vr for v in vars_], [values[v.name] for v in vars_])

    def _apply_arrays(self, fn: str, vars_: Sequence[Variable], values: Mapping[str, Any]) -> None:
        """Set array elements: each array whole, its other elements as last set (the FMU never changes
        its own inputs and parameters, and a get is not allowed before initialisation)."""
        segments: dict[int, list] = {}
        for v in vars_:
            if "size" in v.extra:
                segment = segments.setdefault(v.vr, list(self._arrays[v.vr]))
                segment[v.extra["element"]] = values[v.name]
            else:
                segments[v.vr] = [values[v.name]]
        self._call(fn, list(segments), [x for segment in segments.values() for x in segment])
        for vr, segment in segments.items():
            if vr in self._arrays:
                self._arrays[vr][:] = segment

    # values: fast path -------------------------------------------------------------------------------
    def status_error(self, function: str, status: int) -> ComponentError | SimulationTerminated:
        """The error for a bad status (fmi2DoStep's Discard with fmi2Terminated true: the end the FMU asked for)."""
        label = status_name(status)
        if function == "fmi2DoStep" and status == 2:
            ended = self._fmi2_terminated()
            if ended is not None:
                return ended
            label += " without asking to terminate (fmi2Terminated is false)"
        return ComponentError(f"component {self.name!r}: {function} returned {label}; FMU log: {self.log_tail()}",
                              component=self.name)

    def termination(self, time: float | None) -> SimulationTerminated:
        """The end of the run this FMU asked for (terminateSimulation), at `time` if known."""
        at = f" at t = {time:.12g} s" if time is not None else ""
        return SimulationTerminated(f"component {self.name!r} asked to end the simulation{at}", self.name, time)

    def _fmi2_terminated(self) -> SimulationTerminated | None:
        """After fmi2DoStep returned Discard: the FMU's request to end the run (fmi2GetBooleanStatus
        (fmi2Terminated)) with the time it reached (fmi2LastSuccessfulTime), or None if it did not ask."""
        from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
        try:
            if not self._fmu.getBooleanStatus(fmi2Terminated):
                return None
        except Exception:
            return None
        try:
            time: float | None = float(self._fmu.getRealStatus(fmi2LastSuccessfulTime))
        except Exception:
            time = None
        return self.termination(time)

    def inner_names(self) -> Mapping[str, str]:
        return {n: n for n in self._variables}

    def input_files(self) -> list:
        return [self.path]

    def set_input_derivatives(self, names: Sequence[str], derivatives: Sequence[float]) -> None:
        buf, flush = self.derivative_writer(names)
        buf[:] = list(derivatives)
        flush()

    # state ---------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        if not self.can_get_set_state:
            return super().get_state()
        return self._call("getFMUState" if self.is_fmi3 else "getFMUstate")

    def set_state(self, state: Any) -> None:
        if not self.can_get_set_state:
            super().set_state(state)
        self._call("setFMUState" if self.is_fmi3 else "setFMUstate", state)

    def free_state(self, state: Any) -> None:
        if self.can_get_set_state and state is not None:
            self._call("freeFMUState" if self.is_fmi3 else "freeFMUstate", state)

    def reset(self) -> None:
        """Return to the state after instantiation (fmi2Reset / fmi3Reset): start values from the model
        description; values set before instantiation and not yet applied are dropped too."""
        self._call("reset")
        self._pending = {}
        if self._sizes:   # the FMU's structural parameters are back at their start values
            self._sizes = {}
            self._variables = read_variables(self.model_description, self.is_fmi3)
            self._arrays = {}
        self._reset_arrays()
