"""The inputs a master writes into a model-exchange FMU (cosim.fmi.model_exchange), seen from its integrator.

Held inputs jump at communication points, which makes the right-hand side discontinuous there: the integrator
starts again where one jumped. (Carried across the jump, CVODE's history smears it: on a feedback pair of
state_space FMUs at 5 ms steps that was 10 times the error of restarting, and above the hold's own error.)
Linearly interpolated inputs (input_approximation = "linear") are set at every evaluation from the values at
the step's start and the slopes the master gave; they are continuous up to the O(h^2) difference between an
extrapolated end value and the next start value, which the integrator carries across without a restart.
"""
from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Any


class DrivenInputs:
    """The Float inputs of one component that the master writes (several writers add theirs), read back with
    one get call at the start of each step."""

    def __init__(self, component: Any) -> None:
        self.component = component
        self.names: list[str] = []
        self.slope_names: list[str] = []
        self.discrete = False        # a non-Float input is written: treat every step as a jump
        self.slopes: ctypes.Array | None = None
        self._ready = False

    def add(self, names: Sequence[str], slopes: bool = False) -> ctypes.Array | None:
        """Record written inputs; with `slopes`, return the buffer the master writes their slopes into."""
        comp = self.component
        self._ready = False     # prepared again (with the instance of the run) at the next step
        for n in names:
            var = comp.variable(n)
            if var.type != "Float64":
                self.discrete = True
            elif n not in self.names:
                self.names.append(n)
        if not slopes:
            return None
        self.slope_names = list(names)
        self.slopes = (ctypes.c_double * len(names))()
        return self.slopes

    def _prepare(self) -> None:
        comp = self.component
        void, size = ctypes.c_void_p, ctypes.c_size_t
        fmi3 = comp.is_fmi3
        names = self.names
        self.vr = comp.real_vrs(names, "reading")
        n = self.n = len(names)
        self.u0, self.previous, self.u = ((ctypes.c_double * max(n, 1))() for _ in range(3))
        args = (void, void, size, void) + ((size,) if fmi3 else ())
        self.get_name, self.set_name = ("fmi3GetFloat64", "fmi3SetFloat64") if fmi3 else ("fmi2GetReal", "fmi2SetReal")
        self._get, self._set = (comp.logged(f, ctypes.CFUNCTYPE(ctypes.c_int, *args)(
            ctypes.cast(getattr(comp.dll, f), void).value)) for f in (self.get_name, self.set_name))
        self.inst = ctypes.cast(comp.instance, void).value
        self.extra = (n,) if fmi3 else ()
        index = {name: i for i, name in enumerate(names)}
        self.slot = [index[name] for name in self.slope_names]
        self.held = [i for i in range(n) if i not in self.slot]
        self.t0 = 0.0
        self._ready = True
        self.first = True

    def restart(self) -> None:
        """A new run (after initialisation): no previous values to compare with."""
        self.first = True

    def begin(self, t0: float) -> bool:
        """At the start of a step: read the inputs; whether a held one changed since the last step."""
        if not self._ready:
            self._prepare()
        if self.n:
            st = self._get(self.inst, ctypes.addressof(self.vr), self.n, ctypes.addressof(self.u0), *self.extra)
            if st > 1:
                raise self.component.status_error(self.get_name, st)
        jumped = self.discrete or (not self.first and any(self.u0[i] != self.previous[i] for i in self.held))
        self.first = False
        self.t0 = t0
        self.previous[:self.n] = self.u0[:self.n]
        return jumped

    def interpolate(self, t: float) -> None:
        """Set the interpolated inputs at t (before an evaluation of the right-hand side)."""
        dt = t - self.t0
        u, u0, slopes = self.u, self.u0, self.slopes
        for i in range(self.n):
            u[i] = u0[i]
        for j, i in enumerate(self.slot):
            u[i] = u0[i] + slopes[j] * dt
        st = self._set(self.inst, ctypes.addressof(self.vr), self.n, ctypes.addressof(u), *self.extra)
        if st > 1:
            raise self.component.status_error(self.set_name, st)
