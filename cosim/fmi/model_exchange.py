"""Model-exchange FMUs (FMI 2.0 and 3.0) as co-simulation components, integrated by scipy over each step.

The master sees an ordinary component: inputs are set at the communication point and held over
the step, ``do_step(t, h)`` integrates the FMU's continuous states from t to t + h with a scipy
``OdeSolver`` (LSODA by default, any of RK45, RK23, DOP853, Radau, BDF, LSODA) stepped one accepted
step at a time, so that the wrapper handles the three kinds of FMI events itself:

* time events: integration stops exactly at the next event time the FMU announced;
* state events: a sign change of an event indicator across an accepted step is located by
  bisection on the step's dense output (to `event_tolerance`), integration restarts from there;
* step events: ``completedIntegratorStep`` asks for event mode after an accepted step.

At each event the wrapper enters event mode, iterates the discrete states to a fixed point, re-reads
the continuous states and the next time event, and restarts the solver.
"""
from __future__ import annotations

import ctypes
import math
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ComponentError, ConfigError, did_you_mean
from cosim.fmi.cosimulation import FMUComponent

SOLVERS = ("LSODA", "RK45", "RK23", "DOP853", "Radau", "BDF")
DEFAULT_RTOL = 1e-6   # when neither the scenario nor the FMU's DefaultExperiment gives a tolerance


class MEComponent(FMUComponent):
    """A model-exchange FMU run as a co-simulation component.

    `solver` picks the scipy integrator; `rtol`, `atol` and `max_step` go to it. Without `rtol` the
    FMU's DefaultExperiment tolerance is used, else DEFAULT_RTOL; without `atol`, 1e-3 * rtol.
    Variable access, readers and writers are those of FMUComponent (the FMI get/set calls are the same).
    """

    interface = "model-exchange"

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, logging: bool = False, solver: str = "LSODA", rtol: float | None = None,
                 atol: float | None = None, max_step: float = math.inf, event_tolerance: float = 1e-12) -> None:
        canonical = {s.lower(): s for s in SOLVERS}.get(str(solver).lower())   # 'rk45' is 'RK45'
        if canonical is None:
            close = did_you_mean(str(solver), SOLVERS)
            raise ConfigError(f"component {name!r}: solver {solver!r} is not one of {', '.join(SOLVERS)}"
                              f"{close if close.startswith(' (did you mean') else ''}")
        solver = canonical
        self.solver = solver
        self.max_step, self.event_tolerance = float(max_step), float(event_tolerance)
        super().__init__(name, path, parameters, validate, logging)
        md = self.model_description
        declared = md.defaultExperiment.tolerance if md.defaultExperiment is not None else None
        self.rtol = float(rtol if rtol is not None else declared if declared else DEFAULT_RTOL)
        self.atol = float(atol if atol is not None else 1e-3 * self.rtol)
        self.nx = self._state_count()
        self.nz = int(md.numberOfEventIndicators or 0)
        self.events = {"time": 0, "state": 0, "step": 0}

    def _missing_interface(self, md: Any) -> str:
        if md.coSimulation is None:
            return super()._missing_interface(md)
        return (f"component {self.name!r}: FMU {str(self.path)!r} has no model-exchange interface; "
                "load it as a co-simulation FMU (interface = \"co-simulation\")")

    def _fmpy_class(self) -> type:
        from fmpy.fmi2 import FMU2Model
        from fmpy.fmi3 import FMU3Model

        return FMU3Model if self.is_fmi3 else FMU2Model

    # lifecycle -----------------------------------------------------------------------------------
    def _state_count(self) -> int:
        """Continuous states: one per element of each derivative (FMI 3.0 arrays sized by structural parameters)."""
        count = 0
        for d in self.model_description.derivatives:
            vr = d.variable.valueReference
            sizes = [v.extra["size"] for v in self._variables.values() if v.vr == vr and "size" in v.extra]
            count += sizes[0] if sizes else 1
        return count

    def instantiate(self) -> None:
        super().instantiate()
        self.nx = self._state_count()
        self._x = np.zeros(self.nx)
        self._xbuf = (ctypes.c_double * max(self.nx, 1))()
        self._dxbuf = (ctypes.c_double * max(self.nx, 1))()
        self._zbuf = (ctypes.c_double * max(self.nz, 1))()

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._start_time, self._stop_time = start_time, stop_time
        self._t = float(start_time)
        if not self.is_fmi3:
            self._call("setupExperiment", tolerance=self.rtol, startTime=start_time, stopTime=stop_time)

    def enter_initialization(self) -> None:
        self._apply_pending()
        if self.is_fmi3:
            self._call("enterInitializationMode", tolerance=self.rtol, startTime=self._start_time,
                       stopTime=self._stop_time)
        else:
            self._call("enterInitializationMode")

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode")
        self._next_event = math.inf
        self._iterate_discrete_states()
        self._call("enterContinuousTimeMode")
        self._read_states()

    def stepper(self) -> Any:
        return self.do_step

    # integration ---------------------------------------------------------------------------------
    def _iterate_discrete_states(self) -> None:
        """Event mode: update discrete states until they settle; record the next time event."""
        fn = "updateDiscreteStates" if self.is_fmi3 else "newDiscreteStates"
        for _ in range(1000):
            needed, terminate, _nominals, _values, defined, next_time = self._call(fn)
            if terminate:
                raise self._terminated(self._t)
            if not needed:
                break
        else:
            raise ComponentError(f"component {self.name!r}: the event iteration at t = {self._t:g} s did not "
                                 "settle in 1000 passes", component=self.name)
        self._next_event = float(next_time) if defined else math.inf

    def _read_states(self) -> None:
        if self.nx:
            self._call("getContinuousStates", self._xbuf, self.nx)
            self._x = np.array(self._xbuf[:self.nx])

    def _set_point(self, t: float, x: np.ndarray) -> None:
        self._call("setTime", t)
        if self.nx:
            self._xbuf[:self.nx] = x.tolist()
            self._call("setContinuousStates", self._xbuf, self.nx)

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self._set_point(t, x)
        self._call("getContinuousStateDerivatives" if self.is_fmi3 else "getDerivatives", self._dxbuf, self.nx)
        return np.array(self._dxbuf[:self.nx])

    def _indicators(self, t: float, x: np.ndarray) -> np.ndarray:
        if not self.nz:
            return np.zeros(0)
        self._set_point(t, x)
        self._call("getEventIndicators", self._zbuf, self.nz)
        return np.array(self._zbuf[:self.nz])

    def _handle_event(self, kind: str) -> None:
        self.events[kind] += 1
        self._call("enterEventMode")
        self._iterate_discrete_states()
        self._call("enterContinuousTimeMode")
        self._read_states()

    def _completed_step(self) -> bool:
        enter, terminate = self._call("completedIntegratorStep", True)
        if terminate:
            raise self._terminated(self._t)
        return bool(enter)

    def _locate(self, dense: Any, t0: float, t1: float, z0: np.ndarray, crossed: np.ndarray) -> tuple[float, np.ndarray]:
        """Earliest crossing in [t0, t1] of the indicators `crossed`, as the first point past it."""
        lo, hi = t0, t1
        while hi - lo > self.event_tolerance * max(1.0, abs(hi)):
            mid = 0.5 * (lo + hi)
            z = self._indicators(mid, dense(mid))
            if np.any(_crossed(z0[crossed], z[crossed])):
                hi = mid
            else:
                lo = mid
        return hi, dense(hi)

    def do_step(self, t: float, h: float) -> None:
        from scipy import integrate

        t_end = t + h
        self._t = t
        eps = 1e-13 * max(1.0, abs(t_end))
        while self._t < t_end - eps:
            t_stop = min(t_end, self._next_event)
            time_event = self._next_event <= t_end + eps
            if self.nx == 0:
                self._set_point(t_stop, self._x)
                self._t = t_stop
                step_event = self._completed_step()
                if time_event and abs(t_stop - self._next_event) <= eps:
                    self._handle_event("time")
                elif step_event:
                    self._handle_event("step")
                continue
            solver = getattr(integrate, self.solver)(self._rhs, self._t, self._x, t_stop, rtol=self.rtol,
                                                     atol=self.atol, max_step=self.max_step)
            z_prev = self._indicators(self._t, self._x)
            restarted = False
            while solver.status == "running":
                t_prev = solver.t
                message = solver.step()
                if solver.status == "failed":
                    raise ComponentError(f"component {self.name!r}: {self.solver} failed at t = {solver.t:g} s "
                                         f"({message}); FMU log: {self.log_tail()}", component=self.name)
                z = self._indicators(solver.t, solver.y)
                crossed = _crossed(z_prev, z)
                if np.any(crossed):
                    te, xe = self._locate(solver.dense_output(), t_prev, solver.t, z_prev, crossed)
                    self._t, self._x = te, xe
                    self._set_point(te, xe)
                    self._completed_step()
                    self._handle_event("state")
                    restarted = True
                    break
                self._t, self._x = solver.t, solver.y.copy()
                self._set_point(self._t, self._x)
                if self._completed_step():
                    self._handle_event("step")
                    restarted = True
                    break
                z_prev = z
            if restarted:
                continue
            self._t = t_stop
            if time_event and abs(t_stop - self._next_event) <= eps:
                self._handle_event("time")
        self._set_point(t_end, self._x)
        self._t = t_end

    # state ---------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        return super().get_state(), self._t, self._x.copy(), self._next_event

    def set_state(self, state: Any) -> None:
        fmu_state, self._t, x, self._next_event = state
        super().set_state(fmu_state)
        self._x = x.copy()

    def free_state(self, state: Any) -> None:
        super().free_state(state[0])


def _crossed(z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
    """Indicators that changed sign (or reached zero from a non-zero value)."""
    return ((z0 > 0) & (z1 <= 0)) | ((z0 < 0) & (z1 >= 0))


def strip_co_simulation(src: str | Path, dst: str | Path) -> Path:
    """Copy the FMU `src` to `dst` without its CoSimulation element: a model-exchange-only FMU (for tests)."""
    import re

    dst = Path(dst)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                text = re.sub(r"<CoSimulation\b[^>]*/>", "", text)
                text = re.sub(r"<CoSimulation\b.*?</CoSimulation>", "", text, flags=re.S)
                data = text.encode("utf-8")
            zout.writestr(item, data)
    return dst
