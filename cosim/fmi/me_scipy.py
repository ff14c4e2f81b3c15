"""A scipy OdeSolver as the integrator of a model-exchange FMU (cosim.fmi.model_exchange), with the interface of
cosim.fmi.me_solvers.CVodeIntegrator: it lives for the run, `reset` starts it again, `advance(t_out, t_stop)`
stops at t_out, at t_stop or at the first zero crossing of an event indicator.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

from cosim.core.errors import ComponentError
from cosim.fmi.me_solvers import ModelCalls

SCIPY_METHODS = ("LSODA", "RK45", "RK23", "DOP853", "Radau", "BDF")


class ScipyIntegrator:
    """A scipy OdeSolver stepping across communication points: one accepted step at a time, values between
    steps from its dense output; zero crossings of the event indicators located by bisection on that output to
    `event_tolerance`."""

    def __init__(self, calls: ModelCalls, t0: float, rtol: float, atol: float, method: str = "LSODA",
                 max_step: float = math.inf, component: str = "", event_tolerance: float = 1e-12) -> None:
        self.calls, self.component, self.method = calls, component, method
        self.rtol, self.atol, self.max_step, self.event_tolerance = rtol, atol, max_step, event_tolerance
        n = max(calls.nx, 1)
        self._xb, self._dxb, self._zb = (ctypes.c_double * n)(), (ctypes.c_double * n)(), \
            (ctypes.c_double * max(calls.nz, 1))()
        self.x = np.ctypeslib.as_array(self._xb)
        self.x[:] = 0.0
        self._dx = np.ctypeslib.as_array(self._dxb)
        self._z = np.ctypeslib.as_array(self._zb)[:calls.nz]
        self._pxb, self._pdx, self._pz = (ctypes.addressof(b) for b in (self._xb, self._dxb, self._zb))
        self._jac = np.zeros((n, n), order="F")   # column-major, as ModelCalls.jacobian writes it
        self._pjac = self._jac.ctypes.data
        self.steps = self.rhs_count = self.jac_count = 0
        self.reset(t0)

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self.rhs_count += 1
        if self.calls.nx:
            self.x[:] = x
            if self.calls.derivatives(t, self._pxb, self._pdx):
                self.calls.raise_failure()
            return self._dx.copy()
        return np.zeros(1)

    def _jacobian(self, t: float, x: np.ndarray) -> np.ndarray:
        self.jac_count += 1
        self.x[:] = x
        if self.calls.jacobian(t, self._pxb, self._pjac):
            self.calls.raise_failure()
        return self._jac.copy()

    def _indicators(self, t: float, x: np.ndarray) -> np.ndarray:
        self.x[:] = x
        if self.calls.indicators(t, self._pxb, self._pz):
            self.calls.raise_failure()
        return self._z.copy()

    def reset(self, t: float) -> None:
        from scipy import integrate

        self.calls.states(self._pxb)
        self.t, x0 = t, self.x.copy()
        implicit = self.calls.has_jacobian and self.method in ("LSODA", "Radau", "BDF")   # the others take no jac
        self._solver = getattr(integrate, self.method)(self._rhs, t, x0, math.inf, rtol=self.rtol,
                                                       atol=self.atol, max_step=self.max_step,
                                                       **({"jac": self._jacobian} if implicit else {}))
        self._dense, self._t_prev = None, t
        self._pending: np.ndarray | None = None   # indicators that crossed in the last step, past the last t_out
        self._z_prev = self._indicators(t, x0) if self.calls.nz else None
        self._land(t, False)   # the solver's first evaluations left the FMU elsewhere

    def _bound(self, t_stop: float) -> None:
        """Move the solver's end to t_stop, so it goes on from there (scipy has no call for it: t_bound and
        status are attributes its step reads; LSODA keeps its copy as tcrit in rwork[0])."""
        s = self._solver
        if s.t_bound != t_stop and s.t <= t_stop:
            s.t_bound, s.status = t_stop, "running"
            if self.method == "LSODA":
                s._lsoda_solver._integrator.rwork[0] = t_stop

    def _value(self, t: float) -> np.ndarray:
        s = self._solver
        if t == s.t:
            return s.y
        if self._dense is None:
            self._dense = s.dense_output()
        return self._dense(t)

    def advance(self, t_out: float, t_stop: float) -> tuple[float, bool]:
        self._bound(t_stop)
        s = self._solver
        while True:
            if self._pending is not None:
                te = self._locate(max(self.t, self._t_prev), min(s.t, t_out), self._pending)
                if te is not None:
                    self._pending = None
                    return self._land(te, True)
            if s.t >= t_out or s.status != "running":
                return self._land(min(t_out, s.t), False)
            self._t_prev = s.t
            message = s.step()
            self.steps += 1
            self._dense = None
            if s.status == "failed":
                raise ComponentError(f"component {self.component!r}: {self.method} failed at t = {s.t:g} s "
                                     f"({message})", component=self.component)
            if self.calls.nz:
                z = self._indicators(s.t, s.y)
                crossed = _crossed(self._z_prev, z)
                if np.any(crossed):
                    self._pending = crossed
                self._z_prev = z

    def _locate(self, lo: float, hi: float, crossed: np.ndarray) -> float | None:
        """The first point past the earliest crossing of `crossed` in (lo, hi], or None if it lies beyond."""
        z0 = self._indicators(lo, self._value(lo))[crossed]
        if not np.any(_crossed(z0, self._indicators(hi, self._value(hi))[crossed])):
            return None
        while hi - lo > self.event_tolerance * max(1.0, abs(hi)):
            mid = 0.5 * (lo + hi)
            if np.any(_crossed(z0, self._indicators(mid, self._value(mid))[crossed])):
                hi = mid
            else:
                lo = mid
        return hi

    def _land(self, t: float, root: bool) -> tuple[float, bool]:
        x = self._value(t)
        self.t = t
        self.x[:] = x
        if self.calls.set_point(t, self._pxb):
            self.calls.raise_failure()
        return t, root

    def statistics(self) -> dict[str, int]:
        return {"steps": self.steps, "rhs": self.rhs_count, "jacobians": self.jac_count}

    def free(self) -> None:
        self._solver = None


def _crossed(z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
    """Indicators that changed sign (or reached zero from a non-zero value)."""
    return ((z0 > 0) & (z1 <= 0)) | ((z0 < 0) & (z1 >= 0))
