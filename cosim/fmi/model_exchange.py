"""Model-exchange FMUs (FMI 2.0 and 3.0) as co-simulation components, on an integrator that lives for the run.

The master sees an ordinary component: inputs are set at the communication point and held over the step (or
interpolated linearly, with input_approximation = "linear": the slope the master gives is applied at every
evaluation of the right-hand side), and ``do_step(t, h)`` integrates the FMU's continuous states from t to t + h
with one integrator made after initialisation (cosim.fmi.me_solvers: CVODE by default, BDF or Adams; or a scipy
OdeSolver, cosim.fmi.me_scipy). It keeps its order and step size across communication points, so the global error
follows the tolerance, not the number of communication steps. It starts again (order 1) only where the
standard's trajectory does: after an event, a state restore (set_state: step-control rollbacks, iterative
coupling) and a change of the FMU's values from outside between steps (set: an [[events]] action). Events are
handled as FMI 2.0 and 3.0 describe them (cosim.fmi.me_events).

A component whose inputs the master does not write (nothing connected into it) lets the integrator run past
communication points and interpolates there (as FMPy does); one with connected inputs stops at every point,
where its inputs change.

Two paths run the same integrator (integration_note says which one a component takes): with CVODE, a C compiler
and no FMI call log, the right-hand side, root and Jacobian functions and the step itself are C
(cosim.fmi.me_native), and the native kernel calls the step directly (with held inputs: it moves no slopes into
a native step); otherwise (the scipy solvers, a non-Float64 input, no compiler, the call log) they are Python
callbacks into the FMU's C functions (cosim.fmi.me_solvers.ModelCalls). Events are handled in Python on both
(cosim.fmi.me_events).
"""
from __future__ import annotations

import ctypes
import math
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.core.component import Buffer, Fetch, Flush
from cosim.core.errors import ComponentError, ConfigError, did_you_mean
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.me_events import MEEvents
from cosim.fmi.me_inputs import DrivenInputs
from cosim.fmi.me_native import CPath, MEState, NativeME, library
from cosim.fmi.me_scipy import SCIPY_METHODS, ScipyIntegrator
from cosim.fmi.me_solvers import CVODE_METHODS, CVodeIntegrator, ModelCalls
from cosim.fmi.model_description import provides_directional_derivatives

SOLVERS = tuple(f"CVODE:{m}" for m in CVODE_METHODS) + SCIPY_METHODS
DEFAULT_SOLVER = "CVODE:BDF"
DEFAULT_RTOL = 1e-6   # when neither the scenario nor the FMU's DefaultExperiment gives a tolerance
STEP_CONTROL_RATIO = 1e-2   # under step control, the component's rtol is at most this times the step tolerance
# The integrators' local tolerances are this fraction of the component's rtol and atol: a local error test at
# rtol lets the global error of a run grow to 15-130 rtol (CVODE BDF, x' = -x to 10 s); at rtol / 10 it stays
# within a few rtol (BDF 1.5-25, Adams and LSODA below 3) and falls in proportion to it.
LOCAL_TOLERANCE_FRACTION = 0.1
# The Jacobian of the right-hand side: "auto" the FMU's directional derivatives where it provides them, else
# difference quotients; "fmu" the FMU's (an error where it provides none); "difference" always difference quotients.
JACOBIANS = ("auto", "fmu", "difference")
_TAKES_JACOBIAN = tuple(f"CVODE:{m}" for m in CVODE_METHODS) + ("LSODA", "Radau", "BDF")


def _in_state(field: str) -> property:
    """An attribute kept in the component's MEState (the C step's struct on the C path), so that Python's event
    handling and the C step see the same time, next time event and flags."""
    return property(lambda self: getattr(self._head, field), lambda self, v: setattr(self._head, field, v))


def solver_name(name: str, component: str) -> str:
    """The canonical name of a solver given in a scenario: "cvode" / "cvode:BDF" / "cvode:Adams" for CVODE,
    a scipy method by its name ("LSODA", as before CVODE came) or with a "scipy:" prefix; any case."""
    key = str(name).strip().lower()
    key = key[len("scipy:"):] if key.startswith("scipy:") else key
    key = "cvode:bdf" if key == "cvode" else key
    canonical = {s.lower(): s for s in SOLVERS}.get(key)
    if canonical is None:
        close = did_you_mean(str(name), SOLVERS)
        raise ConfigError(f"component {component!r}: solver {name!r} is not one of {', '.join(SOLVERS)} (the "
                          f"last {len(SCIPY_METHODS)} are scipy's, also as scipy:NAME; CVODE is CVODE:BDF)"
                          f"{close if close.startswith(' (did you mean') else ''}")
    return canonical


class MEComponent(MEEvents, CPath, FMUComponent):
    """A model-exchange FMU run as a co-simulation component.

    `solver` picks the integrator (solver_name); `rtol` and `atol` are the run's tolerances, the integrator's
    local ones LOCAL_TOLERANCE_FRACTION of them; `max_step` goes to it. Without `rtol` the FMU's
    DefaultExperiment tolerance is used, else DEFAULT_RTOL; without `atol`, 1e-3 * rtol. `jacobian` (JACOBIANS)
    says where the Jacobian of the right-hand side comes from.
    Variable access, readers and writers are those of FMUComponent (the FMI get/set calls are the same).
    """

    interface = "model-exchange"
    _t = _in_state("t")
    _next_event = _in_state("next_event")
    _dirty = _in_state("dirty")       # values changed from outside: the integrator starts again at the next step
    _no_restore = _in_state("no_restore")   # completedIntegratorStep's noSetFMUStatePriorToCurrentPoint

    def __init__(self, name: str, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 validate: bool = True, logging: bool = False, solver: str = DEFAULT_SOLVER,
                 rtol: float | None = None, atol: float | None = None, max_step: float = math.inf,
                 event_tolerance: float | None = None, jacobian: str = "auto") -> None:
        self._head = MEState(no_restore=1)
        self._native: NativeME | None = None   # the C path, where it runs (_c_path)
        self._c_path, self._why_python, self._kernel_driven = False, "", False
        self._read_names: list[str] = []   # what the master reads: the C step's outputs
        self.solver = solver_name(solver, name)
        if jacobian not in JACOBIANS:
            raise ConfigError(f"component {name!r}: solver: jacobian {jacobian!r} is not one of {', '.join(JACOBIANS)}"
                              f"{did_you_mean(str(jacobian), JACOBIANS)}")
        if jacobian == "fmu" and self.solver not in _TAKES_JACOBIAN:
            raise ConfigError(f"component {name!r}: solver: jacobian = \"fmu\" needs an implicit solver "
                              f"({', '.join(_TAKES_JACOBIAN)}); {self.solver} uses no Jacobian")
        if event_tolerance is not None and self.solver.startswith("CVODE"):
            raise ConfigError(f"component {name!r}: solver: event_tolerance applies to the scipy solvers (bisection "
                              f"on their dense output); {self.solver} locates zero crossings itself, to about 100 "
                              "units of rounding of the time: leave event_tolerance out")
        self.max_step = float(max_step)
        self.event_tolerance = 1e-12 if event_tolerance is None else float(event_tolerance)
        self.integrator: CVodeIntegrator | ScipyIntegrator | None = None
        super().__init__(name, path, parameters, validate, logging)
        md = self.model_description
        declared = md.defaultExperiment.tolerance if md.defaultExperiment is not None else None
        self.rtol = float(rtol if rtol is not None else declared if declared else DEFAULT_RTOL)
        self.atol = float(atol if atol is not None else 1e-3 * self.rtol)
        self._atol_given = atol is not None
        self.nx = self._state_count()
        self.nz = int(md.numberOfEventIndicators or 0)
        self.events = {"time": 0, "state": 0, "step": 0}
        self.event_log: deque[tuple[float, str]] = deque(maxlen=10_000)   # (time, kind) of the latest events
        self.event_rows: list[list] = []   # with record_events: [t, before, after] of each event (after None: it ended)
        self._event_names: list[str] | None = None
        self._inputs = DrivenInputs(self)   # the inputs the master writes: stop at every communication point
        self.jacobian = self._jacobian_source(jacobian)

    def _jacobian_source(self, wanted: str) -> str:
        """"fmu" or "difference": where the Jacobian comes from (scalar states only: the columns are seeded one
        state value reference at a time)."""
        provided = provides_directional_derivatives(self.path, self.model_description)
        scalar = self.nx == len(self.model_description.derivatives)
        if wanted == "fmu" and not (provided and scalar):
            why = ("does not declare providesDirectionalDerivative" + ("s" if self.is_fmi3 else "")
                   if not provided else "has array states")
            raise ConfigError(f"component {self.name!r}: solver: jacobian = \"fmu\", but FMU {str(self.path)!r} {why}; "
                              "leave jacobian out (difference quotients)")
        if wanted == "difference" or self.solver not in _TAKES_JACOBIAN:
            return "difference"
        return "fmu" if provided and scalar else "difference"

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
        self._inputs = DrivenInputs(self)   # the writers of this instance add theirs
        self._initialised = False
        self._no_restore = True   # completedIntegratorStep's noSetFMUStatePriorToCurrentPoint
        void = ctypes.c_void_p
        flag = ctypes.c_bool if self.is_fmi3 else ctypes.c_int
        self._enter, self._stop_flag = flag(), flag()
        fname = ("fmi3" if self.is_fmi3 else "fmi2") + "CompletedIntegratorStep"
        fn = ctypes.CFUNCTYPE(ctypes.c_int, void, ctypes.c_int, void, void)(ctypes.cast(getattr(self.dll, fname),
                                                                                       void).value)
        inst = ctypes.cast(self.instance, void).value
        self._completed_call = self.logged(fname, fn)
        self._completed_args = (inst, ctypes.addressof(self._enter), ctypes.addressof(self._stop_flag))
        jacobian_vrs = self._jacobian_vrs() if self.jacobian == "fmu" else None
        self.calls = ModelCalls(self.dll, self.logged, self.instance, self.is_fmi3, self.nx, self.nz,
                                self.status_error, jacobian_vrs)
        self._native, self._why_python = None, self._python_reason(library)
        if not self._why_python:
            self._native = NativeME(library(), self.dll, self.instance, self.is_fmi3, self.nx, self.nz, jacobian_vrs)
            self._head = self._native.head
        self._read_names = []

    def _jacobian_vrs(self) -> tuple[list[int], list[int]]:
        """The value references of the states and of their derivatives, in state order."""
        derivatives = [d.variable for d in self.model_description.derivatives]
        return [d.derivative.valueReference for d in derivatives], [d.valueReference for d in derivatives]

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
        self._c_path = self._native is not None
        self._c_bound, self._kernel_driven = False, False
        if self._c_path:
            self._why_python = ""   # what kept the last run's step out of the kernel, if anything
        self._head.first, self._head.pending = 1, 0
        self._head.stop_time = math.inf if self._stop_time is None else self._stop_time
        self._make_integrator()
        self._inputs.restart()
        self._initialised = True
        self._dirty = False

    def _make_integrator(self) -> None:
        if self.integrator is not None:
            self.integrator.free()
        common = dict(rtol=LOCAL_TOLERANCE_FRACTION * self.rtol, atol=LOCAL_TOLERANCE_FRACTION * self.atol,
                      max_step=self.max_step, component=self.name)
        if self._c_path:
            self.integrator = CVodeIntegrator(self.calls, self._t, method=self.solver[6:],
                                              native=self._native.callbacks(), **common)
            self._native.attach(self.integrator)
        elif self.solver.startswith("CVODE:"):
            self.integrator = CVodeIntegrator(self.calls, self._t, method=self.solver[6:], **common)
        else:
            self.integrator = ScipyIntegrator(self.calls, self._t, method=self.solver,
                                              event_tolerance=self.event_tolerance, **common)

    def limit_tolerance(self, tolerance: float) -> bool:
        """Step control at `tolerance`: integrate at least STEP_CONTROL_RATIO times tighter, so the controller's
        estimate sees the coupling error, not the integrator's own."""
        rtol = min(self.rtol, STEP_CONTROL_RATIO * tolerance)
        if rtol < self.rtol:
            self.atol = self.atol if self._atol_given and self.atol < 1e-3 * rtol else 1e-3 * rtol
            self.rtol = rtol
            if self.integrator is not None:
                self._make_integrator()
        return True

    def stepper(self) -> Any:
        return self.do_step

    def set(self, values: Mapping[str, Any]) -> None:
        super().set(values)
        if getattr(self, "_initialised", False):
            self._dirty = True   # values changed from outside: the integrator starts again at the next step

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        written = [n for n in names if self.variable(n).causality == "input"]
        if written:
            self._inputs.add(written)
            self._c_bound = False
        return super().writer(names)

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        self._read_names += [n for n in names if n not in self._read_names]
        self._c_bound = False
        return super().reader(names)

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        """Linear inputs: the slopes the master gives apply over the next step, u(t) = u(t0) + du (t - t0) at
        every evaluation of the right-hand side (both FMI versions: the wrapper sets them, not the FMU)."""
        self.real_vrs(names, "input derivatives")
        self._c_bound = False
        return self._inputs.add(names, slopes=True), lambda: None

    # integration ---------------------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        if self.integrator is None:
            raise ComponentError(f"component {self.name!r} is not initialised", component=self.name)
        if not self._c_bound:
            self._bind_c_path()
        integrator = self.integrator
        if self._c_path:
            code = self._native.step(t, h)
            if code:
                self._finish_c_step(code)
            return
        t_end = t + h
        self._t = t
        inputs = self._inputs
        driven = bool(inputs.names) or inputs.discrete
        if driven and inputs.begin(t):
            self._dirty = True
        if inputs.slopes is not None:
            self.calls.inputs = inputs.interpolate
        if self._dirty:
            self._restart(t)
        eps = 1e-13 * max(1.0, abs(t_end))
        if abs(self._next_event - t_end) <= eps:
            t_end = self._next_event    # the event is the communication point: handle it there
        horizon = t_end if driven else self._stop_time if self._stop_time is not None else math.inf
        while True:
            t_stop = min(self._next_event, max(horizon, t_end))
            reached, root = integrator.advance(t_end, t_stop)
            self._t = reached
            step_event = self._completed_step()
            if reached >= self._next_event:
                self._handle_event("time")
            elif root:
                self._handle_event("state")
            elif step_event:
                self._handle_event("step")
            elif reached < t_end:
                raise ComponentError(f"component {self.name!r}: {self.solver} stopped at t = {reached:.12g} s "
                                     f"before {t_end:.12g} s without an event", component=self.name)
            if reached >= t_end:
                break
        self._t = t + h

    def _restart(self, t: float) -> None:
        """The FMU's values changed from outside at t (set, set_state): states read back, integrator restarted."""
        self._dirty = False
        if self.nx:
            self._call("setTime", t)
        self.integrator.reset(t)

    # state ---------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        """The FMU's state with the time and next time event. The integrator's history cannot be saved, so it
        starts again from here at the next step, as it does after set_state: a repeated step repeats exactly."""
        self._no_restore = False
        state = super().get_state(), self._t, self._next_event
        self._dirty = True
        return state

    def set_state(self, state: Any) -> None:
        fmu_state, self._t, self._next_event = state
        super().set_state(fmu_state)
        self._restart(self._t)
        if self.event_rows:   # the events after the restored time were not (a rollback, a coupling iteration)
            self.event_rows = [r for r in self.event_rows if r[0] <= self._t]

    def free_state(self, state: Any) -> None:
        super().free_state(state[0])

    def free(self) -> None:
        integrator, self.integrator = getattr(self, "integrator", None), None
        if integrator is not None:
            self.statistics = integrator.statistics()   # steps and right-hand sides of the run, kept after it
            if self._c_path:    # the Jacobians C took from the FMU
                self.calls.jacobian_calls, self._head.jacobian_calls = self._head.jacobian_calls, 0
            integrator.free()
        super().free()

