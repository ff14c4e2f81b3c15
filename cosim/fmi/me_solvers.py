"""The integrators of model-exchange FMUs (cosim.fmi.model_exchange): CVODE through the SUNDIALS libraries fmpy
ships, or a scipy OdeSolver (cosim.fmi.me_scipy), each living for the whole run.

An integrator is made once after initialisation and keeps its history (order, step size, Jacobian) from one
communication point to the next; `reset` starts it again from the FMU's current states, which the component does
only after an event, a state restore or a change of the FMU's values from outside (a `[[events]]` action).
`advance(t_out, t_stop)` integrates towards t_out without ever stepping past t_stop (a time event, or t_out itself
when the inputs change at communication points), stops early at the first zero crossing of an event indicator and
returns the time reached and whether it stopped at a crossing. The states at that time are then in the FMU.

The right-hand side calls the FMU through `ModelCalls`: the FMI functions as plain C prototypes taking addresses,
so one evaluation is three C calls and no allocation. Where the FMU provides directional derivatives
(providesDirectionalDerivative(s)) and the component asks for them, the Jacobian of the right-hand side comes from
nx calls of fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative, one column each, instead of CVODE's (or
scipy's) nx difference quotients.
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np

from cosim.core.errors import ComponentError

CVODE_METHODS = ("BDF", "Adams")
_void, _size = ctypes.c_void_p, ctypes.c_size_t
_VECTOR_CALL = ctypes.CFUNCTYPE(ctypes.c_int, _void, _void, _size)


class ModelCalls:
    """The FMU's continuous-time functions (FMI 2.0 or 3.0) as C calls on one instance, with status checks.

    `inputs` (set by the component for linearly interpolated inputs) runs before each evaluation at t.
    `jacobian_vrs` (the value references of the states and of their derivatives, in state order) makes
    `jacobian` available: the FMU's directional derivatives."""

    def __init__(self, dll: Any, logged: Callable[[str, Any], Any], instance: Any, fmi3: bool, nx: int, nz: int,
                 error: Callable[[str, int], Exception],
                 jacobian_vrs: tuple[list[int], list[int]] | None = None) -> None:
        p = "fmi3" if fmi3 else "fmi2"
        names = {"set_x": p + "SetContinuousStates", "get_x": p + "GetContinuousStates",
                 "get_dx": p + ("GetContinuousStateDerivatives" if fmi3 else "GetDerivatives"),
                 "get_z": p + "GetEventIndicators"}
        self.names = names
        self.inst = ctypes.cast(instance, _void).value if not isinstance(instance, int) else instance
        for key, fname in names.items():
            setattr(self, "_" + key, logged(fname, _VECTOR_CALL(ctypes.cast(getattr(dll, fname), _void).value)))
        self._set_time = logged(p + "SetTime", ctypes.CFUNCTYPE(ctypes.c_int, _void, ctypes.c_double)(
            ctypes.cast(getattr(dll, p + "SetTime"), _void).value))
        self.set_time_name = p + "SetTime"
        self.nx, self.nz = nx, nz
        self.error = error
        self.inputs: Callable[[float], None] | None = None
        self.failure: Exception | None = None   # the FMU's failure inside a callback, raised after CVode returns
        self.has_jacobian = jacobian_vrs is not None and nx > 0
        self.jacobian_calls = 0   # Jacobians from the FMU's directional derivatives
        if self.has_jacobian:
            self._directional_setup(dll, logged, p, *jacobian_vrs)

    def _directional_setup(self, dll: Any, logged: Callable[[str, Any], Any], prefix: str, states: list[int],
                           derivatives: list[int]) -> None:
        self.dir_name = prefix + "GetDirectionalDerivative"
        extra = (_size, _void, _size) if prefix == "fmi3" else (_void,)   # 3.0: seed and sensitivity counted
        prototype = ctypes.CFUNCTYPE(ctypes.c_int, _void, _void, _size, _void, _size, _void, *extra)
        self._dir = logged(self.dir_name, prototype(ctypes.cast(getattr(dll, self.dir_name), _void).value))
        self._fmi3_dir = prefix == "fmi3"
        self._known = (ctypes.c_uint * len(states))(*states)
        self._unknown = (ctypes.c_uint * len(derivatives))(*derivatives)
        self._seed = ctypes.c_double(1.0)
        self._known_p, self._unknown_p = ctypes.addressof(self._known), ctypes.addressof(self._unknown)
        self._seed_p = ctypes.addressof(self._seed)

    def fail(self, function: str, status: int) -> int:
        self.failure = self.error(function, status)
        return -1

    def set_point(self, t: float, x: int) -> int:
        """Time, inputs and states (x: the address of nx doubles); 0, or -1 after recording the failure."""
        st = self._set_time(self.inst, t)
        if st > 1:
            return self.fail(self.set_time_name, st)
        if self.inputs is not None:
            try:
                self.inputs(t)
            except Exception as exc:   # inside CVODE's callback: an exception would be lost
                self.failure = exc
                return -1
        if self.nx:
            st = self._set_x(self.inst, x, self.nx)
            if st > 1:
                return self.fail(self.names["set_x"], st)
        return 0

    def derivatives(self, t: float, x: int, dx: int) -> int:
        if self.set_point(t, x):
            return -1
        st = self._get_dx(self.inst, dx, self.nx)
        return self.fail(self.names["get_dx"], st) if st > 1 else 0

    def indicators(self, t: float, x: int, z: int) -> int:
        if self.set_point(t, x):
            return -1
        st = self._get_z(self.inst, z, self.nz)
        return self.fail(self.names["get_z"], st) if st > 1 else 0

    def jacobian(self, t: float, x: int, jac: int) -> int:
        """d(der x)/dx at (t, x) into the nx * nx doubles at address jac, column-major (CVODE's dense layout): column
        j is the directional derivative along state j. 0, or -1 after recording the failure."""
        self.jacobian_calls += 1
        if self.set_point(t, x):
            return -1
        nx, call, inst, unknown, seed = self.nx, self._dir, self.inst, self._unknown_p, self._seed_p
        for j in range(nx):
            column, known = jac + 8 * nx * j, self._known_p + 4 * j
            st = (call(inst, unknown, nx, known, 1, seed, 1, column, nx) if self._fmi3_dir else
                  call(inst, unknown, nx, known, 1, seed, column))
            if st > 1:
                return self.fail(self.dir_name, st)
        return 0

    def states(self, x: int) -> None:
        """The FMU's continuous states into the nx doubles at address x."""
        if self.nx:
            st = self._get_x(self.inst, x, self.nx)
            if st > 1:
                raise self.error(self.names["get_x"], st)

    def raise_failure(self) -> None:
        failure, self.failure = self.failure, None
        if failure is not None:
            raise failure


def _callbacks(calls: ModelCalls, jac_data: int) -> tuple[Any, Any, Any]:
    """CVODE's right-hand side, root function and (where `calls` has one) Jacobian over `calls`, as C function
    pointers (kept alive by the integrator); the Jacobian goes into the dense matrix data at jac_data."""
    from_address = ctypes.c_void_p.from_address

    def address(v: int) -> int:
        """The data of serial N_Vector v: v->content->data (after sunindextype length, int own_data)."""
        return from_address(from_address(v).value + 16).value
    nx, rhs, roots = calls.nx, calls.derivatives, calls.indicators

    def f(t: float, y: int, ydot: int, _: Any) -> int:
        if nx:
            return rhs(t, address(y), address(ydot))
        ctypes.c_double.from_address(address(ydot)).value = 0.0
        return 0

    def g(t: float, y: int, gout: int, _: Any) -> int:
        return roots(t, address(y), gout)

    def jac(t: float, y: int, _fy: Any, _matrix: Any, _data: Any, _t1: Any, _t2: Any, _t3: Any) -> int:
        return calls.jacobian(t, address(y), jac_data)
    f_c = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, _void, _void, _void)(f)
    g_c = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, _void, _void, _void)(g)
    j_c = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, *(_void,) * 7)(jac) if calls.has_jacobian else None
    return f_c, g_c, j_c


def _prototypes(sundials_cvode: Any) -> SimpleNamespace:
    """CVODE's functions as prototypes of their own, taking addresses (fmpy's are left as fmpy declared them)."""
    d, i, v = ctypes.c_double, ctypes.c_int, _void
    return SimpleNamespace(**{name: ctypes.CFUNCTYPE(ctypes.c_int, *args)(ctypes.cast(getattr(
        sundials_cvode, name), v).value) for name, args in (
            ("CVodeInit", (v, v, d, v)), ("CVodeReInit", (v, d, v)), ("CVodeRootInit", (v, i, v)),
            ("CVodeSStolerances", (v, d, d)), ("CVodeSetStopTime", (v, d)), ("CVodeClearStopTime", (v,)),
            ("CVodeGetNumSteps", (v, v)), ("CVodeGetNumRhsEvals", (v, v)), ("CVode", (v, d, v, v, i)),
            ("CVodeSetJacFn", (v, v)), ("CVodeGetNumJacEvals", (v, v)), ("CVodeGetNumLinRhsEvals", (v, v)),
            ("CVodeSetUserData", (v, v)))})


class CVodeIntegrator:
    """CVODE (SUNDIALS 7, as shipped with fmpy): BDF or Adams-Moulton, Newton iteration with the dense linear
    solver, root finding on the event indicators. The Jacobian is the FMU's directional derivatives where
    `calls` has them, else CVODE's difference quotients."""

    def __init__(self, calls: ModelCalls, t0: float, rtol: float, atol: float, method: str = "BDF",
                 max_step: float = math.inf, component: str = "",
                 native: tuple[int, int, int | None, int] | None = None) -> None:
        from fmpy.sundials import cvode as cv
        from fmpy.sundials import sundials_context as sc
        from fmpy.sundials.libraries import sundials_core, sundials_cvode, sundials_sunmatrixdense
        from fmpy.sundials.nvector_serial import NV_DATA_S, N_VDestroy_Serial, N_VNew_Serial
        from fmpy.sundials.sundials_types import SUN_COMM_NULL, SUNContext
        from fmpy.sundials.sunlinsol_dense import SUNLinSol_Dense
        from fmpy.sundials.sunmatrix_dense import SUNDenseMatrix

        self.calls, self.component, self.method = calls, component, method
        self.t = t0
        self._cv, self._lib = cv, sundials_cvode
        self._core = sundials_core
        self._destroy = N_VDestroy_Serial
        self.nx = n = max(calls.nx, 1)   # CVODE needs one state: a model without states integrates a dummy
        self.ctx = SUNContext()
        self._check(sc.SUNContext_Create(SUN_COMM_NULL, ctypes.byref(self.ctx)), "SUNContext_Create")
        self.y = N_VNew_Serial(n, self.ctx)
        self._py = ctypes.cast(NV_DATA_S(self.y), _void).value
        self.x = np.ctypeslib.as_array(NV_DATA_S(self.y), (n,))
        self.x[:] = 0.0
        calls.states(self._py)
        self.mem = cv.CVodeCreate(cv.CV_BDF if method == "BDF" else cv.CV_ADAMS, self.ctx)
        self.A = SUNDenseMatrix(n, n, self.ctx)
        matrix_data = ctypes.CFUNCTYPE(_void, _void)(ctypes.cast(sundials_sunmatrixdense.SUNDenseMatrix_Data,
                                                                 _void).value)
        self.data, self.jacobian_data = self._py, matrix_data(ctypes.cast(self.A, _void).value)
        if native is None:
            self._f, self._g, self._j = _callbacks(calls, self.jacobian_data)
            f, g, j = (None if c is None else ctypes.cast(c, _void).value for c in (self._f, self._g, self._j))
        else:
            f, g, j, user_data = native
        lib = _prototypes(sundials_cvode)
        self._lib = lib
        self._y = ctypes.cast(self.y, _void).value
        self._check(lib.CVodeInit(self.mem, f, t0, self._y), "CVodeInit")
        if native is not None:
            self._check(lib.CVodeSetUserData(self.mem, user_data), "CVodeSetUserData")
        self._check(lib.CVodeSStolerances(self.mem, rtol, atol), "CVodeSStolerances")
        if calls.nz:
            self._check(lib.CVodeRootInit(self.mem, calls.nz, g), "CVodeRootInit")
            self._check(cv.CVodeSetNoInactiveRootWarn(self.mem), "CVodeSetNoInactiveRootWarn")
        self.LS = SUNLinSol_Dense(self.y, self.A, self.ctx)
        from fmpy.sundials.cvode_ls import CVodeSetLinearSolver
        self._check(CVodeSetLinearSolver(self.mem, self.LS, self.A), "CVodeSetLinearSolver")
        if j is not None:
            self._check(lib.CVodeSetJacFn(self.mem, j), "CVodeSetJacFn")
        if math.isfinite(max_step):
            self._check(cv.CVodeSetMaxStep(self.mem, max_step), "CVodeSetMaxStep")
        self._check(cv.CVodeSetMaxNumSteps(self.mem, 100_000), "CVodeSetMaxNumSteps")
        self._cvode = lib.CVode
        self._set_point = calls.set_point
        self._tret = ctypes.c_double(t0)
        self._tret_p = ctypes.addressof(self._tret)
        self._count = ctypes.c_long()
        self._stop = math.nan   # the stop time CVODE holds (it forgets it once reached)

    def _check(self, flag: int, function: str) -> None:
        if flag < 0:
            self.calls.raise_failure()
            raise self.error(flag, function)

    def error(self, flag: int, function: str) -> ComponentError:
        """The error for CVODE's failure `flag` in `function` at the integrator's time."""
        names = {-1: "CV_TOO_MUCH_WORK", -2: "CV_TOO_MUCH_ACC", -3: "CV_ERR_FAILURE: the error test failed "
                     "repeatedly", -4: "CV_CONV_FAILURE: the corrector did not converge", -8: "CV_RHSFUNC_FAIL",
                 -12: "CV_RTFUNC_FAIL"}
        return ComponentError(f"component {self.component!r}: {function} failed at t = {self.t:.12g} s "
                              f"(CVODE flag {flag}{': ' + names[flag] if flag in names else ''}); loosen rtol/atol "
                              "or try method = \"CVODE:BDF\" for a stiff model", component=self.component)

    def reset(self, t: float) -> None:
        """Start again at t from the FMU's states (after an event or a restore): order 1, a new first step."""
        self.calls.states(self._py)
        self._check(self._lib.CVodeReInit(self.mem, t, self._y), "CVodeReInit")
        self._stop = math.nan
        self.t = t

    def advance(self, t_out: float, t_stop: float) -> tuple[float, bool]:
        if t_stop != self._stop:
            if math.isfinite(t_stop):
                self._check(self._lib.CVodeSetStopTime(self.mem, t_stop), "CVodeSetStopTime")
            else:
                self._lib.CVodeClearStopTime(self.mem)
            self._stop = t_stop
        flag = self._cvode(self.mem, t_out, self._y, self._tret_p, 1)   # CV_NORMAL: to t_out, interpolated
        if flag < 0:
            self.calls.raise_failure()
            self._check(flag, "CVode")
        if flag == 1:   # CV_TSTOP_RETURN: CVODE has forgotten the stop time
            self._stop = math.nan
        self.t = t = self._tret.value
        if self._set_point(t, self._py):
            self.calls.raise_failure()
        return t, flag == 2   # CV_ROOT_RETURN

    def statistics(self) -> dict[str, int]:
        """Steps, right-hand sides (with those of the difference-quotient Jacobian: `rhs` counts every evaluation)
        and Jacobian evaluations of the run."""
        lib, out = self._lib, {}
        for key, fn in (("steps", lib.CVodeGetNumSteps), ("rhs", lib.CVodeGetNumRhsEvals),
                        ("jacobians", lib.CVodeGetNumJacEvals), ("jacobian_rhs", lib.CVodeGetNumLinRhsEvals)):
            fn(self.mem, ctypes.addressof(self._count))
            out[key] = int(self._count.value)
        out["rhs"] += out.pop("jacobian_rhs")
        return out

    def free(self) -> None:
        mem, self.mem = getattr(self, "mem", None), None
        if mem:
            self._cv.CVodeFree(ctypes.byref(ctypes.c_void_p(mem)))
            self._destroy(self.y)
            core = self._core   # SUNDIALS 7: the linear solver, the matrix and the context are the caller's
            core.SUNLinSolFree(ctypes.cast(self.LS, _void))
            core.SUNMatDestroy(ctypes.cast(self.A, _void))
            core.SUNContext_Free(ctypes.byref(self.ctx))
