"""A model-exchange component's step in C (me_native.c): CVODE calls C right-hand side, root and Jacobian functions
that call the FMU directly, and the native kernel calls the step itself (a NativeStep).

`NativeME` holds the C struct (`MEState`, in the float64 array the NativeStep hands the kernel) with the addresses
of the FMU's functions (from fmpy's loaded binary) and of CVODE's (from fmpy's SUNDIALS libraries: the same CVODE
the Python callback path drives, cosim.fmi.me_solvers). MEComponent keeps its time, next time event and restart
flag in the struct on both paths, so its Python event handling (cosim.fmi.me_events) is the same code.
"""
from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ComponentError
from cosim.core.native import NativeStep

SOURCE = Path(__file__).resolve().with_name("me_native.c")
ME_DONE, ME_TIME, ME_STATE, ME_STEP, ME_TERMINATE, ME_FMU_ERROR, ME_CVODE_ERROR, ME_EARLY = range(8)
EVENTS = {ME_TIME: "time", ME_STATE: "state", ME_STEP: "step"}
_FUNCTIONS = ("SetTime", "SetContinuousStates", "{dx}", "GetEventIndicators", "CompletedIntegratorStep",
              "GetContinuousStates", "{get}", "{set}", "GetDirectionalDerivative")   # me_native.c's F_* order
STEP = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                        ctypes.c_void_p)
_void = ctypes.c_void_p
_CVODE = ("CVode", "CVodeSetStopTime", "CVodeClearStopTime", "CVodeReInit")   # what me_native.c calls
_NVECTOR = ("N_VGetArrayPointer_Serial",)


class MEState(ctypes.Structure):
    """me_native.c's me_t, field for field."""
    _fields_ = [(n, ctypes.c_double) for n in ("t", "next_event", "stop_time", "step_t", "step_h", "t_end",
                                                "reached", "t0")] + \
               [(n, ctypes.c_int64) for n in ("dirty", "pending", "inputs_in_fmu", "first", "fail_fn", "fail_status",
                                              "cvode_flag", "fmi3", "nx", "nz", "n_in", "n_out", "no_restore",
                                              "jacobian", "jacobian_calls", "n_slope")] + \
               [(n, _void) for n in ("inst", "mem", "y", "x", "jac_data", "vr_in", "vr_out", "jac_states",
                                     "jac_derivatives", "previous", "u", "slot", "sloped", "slopes", "u_now",
                                     "set_time", "set_x", "get_x", "get_dx", "get_z", "completed", "get_real",
                                     "set_real", "directional", "cvode", "set_stop", "clear_stop", "reinit",
                                     "nv_data")]


_library: list[Any] = []   # [the loaded library] or [the reason it is unavailable]


def library() -> ctypes.CDLL | str:
    """me_native.c built (on first use, cached like the kernel), or why it cannot be (no compiler, ...)."""
    if not _library:
        from fmpy.sundials.libraries import sundials_cvode, sundials_nvecserial

        from cosim.core.c_library import NativeUnavailable, load_library
        try:
            missing = [n for lib, names in ((sundials_cvode, _CVODE), (sundials_nvecserial, _NVECTOR))
                       for n in names if not hasattr(lib, n)]
            if missing:
                raise NativeUnavailable(f"fmpy's SUNDIALS libraries lack {', '.join(missing)}")
            lib = load_library(SOURCE, "cosim_me")
            lib.me_size.restype = ctypes.c_size_t
            if lib.me_size() != ctypes.sizeof(MEState):
                raise NativeUnavailable(f"me_native.c's state is {lib.me_size()} bytes, MEState "
                                        f"{ctypes.sizeof(MEState)}")
            _library.append(lib)
        except NativeUnavailable as exc:
            _library.append(str(exc))
    return _library[0]


def _address(dll: Any, name: str) -> int:
    return ctypes.cast(getattr(dll, name), _void).value


class NativeME:
    """The C step of one model-exchange instance: its struct, the arrays it points to, the FMU's functions."""

    def __init__(self, lib: ctypes.CDLL, dll: Any, instance: Any, fmi3: bool, nx: int, nz: int,
                 jacobian_vrs: tuple[list[int], list[int]] | None) -> None:
        self.lib = lib
        self.array = np.zeros((ctypes.sizeof(MEState) + 7) // 8)
        self.head = head = MEState.from_buffer(self.array)
        p = "fmi3" if fmi3 else "fmi2"
        names = {"dx": "GetContinuousStateDerivatives" if fmi3 else "GetDerivatives",
                 "get": "GetFloat64" if fmi3 else "GetReal", "set": "SetFloat64" if fmi3 else "SetReal"}
        self.function_names = [p + f.format(**names) for f in _FUNCTIONS]
        for field, fname in zip(("set_time", "set_x", "get_dx", "get_z", "completed", "get_x", "get_real",
                                 "set_real"), self.function_names):
            setattr(head, field, _address(dll, fname))
        head.inst = ctypes.cast(instance, _void).value if not isinstance(instance, int) else instance
        head.fmi3, head.nx, head.nz, head.fail_fn, head.no_restore = int(fmi3), nx, nz, -1, 1
        head.next_event, head.stop_time, head.first = math.inf, math.inf, 1
        self.keep: list[Any] = []    # the Jacobian's value references, for the struct
        self.bound: list[Any] = []   # the arrays of the last bind (a kept system binds again each run)
        if jacobian_vrs is not None and nx:
            head.directional = _address(dll, self.function_names[-1])
            states, derivatives = ((ctypes.c_uint32 * nx)(*vrs) for vrs in jacobian_vrs)
            self.keep += [states, derivatives]
            head.jac_states, head.jac_derivatives = ctypes.addressof(states), ctypes.addressof(derivatives)
            head.jacobian = 1
        self._step = STEP(_address(lib, "me_step"))
        self._args = (self.array.ctypes.data, 0, 0)
        self.inputs = self.outputs = np.zeros(0)
        self.input_names: tuple[str, ...] = ()
        self.output_names: tuple[str, ...] = ()

    def callbacks(self) -> tuple[int, int, int | None, int]:
        """(right-hand side, roots, Jacobian or None, user data): what CVODE calls, as addresses."""
        lib = self.lib
        jacobian = _address(lib, "me_jacobian") if self.head.jacobian else None
        return _address(lib, "me_rhs"), _address(lib, "me_roots"), jacobian, ctypes.addressof(self.head)

    def attach(self, integrator: Any) -> None:
        """Point the struct at a (new) CVodeIntegrator made with callbacks()."""
        from fmpy.sundials.libraries import sundials_cvode as cv
        from fmpy.sundials.libraries import sundials_nvecserial as nv

        head = self.head
        head.mem, head.y, head.x = integrator.mem, ctypes.cast(integrator.y, _void).value, integrator.data
        head.jac_data = integrator.jacobian_data
        for field, fname in zip(("cvode", "set_stop", "clear_stop", "reinit"), _CVODE):
            setattr(head, field, _address(cv, fname))
        head.nv_data = _address(nv, _NVECTOR[0])   # from the library of fmpy's N_VNew_Serial

    def bind(self, inputs: Sequence[str], input_vrs: Any, outputs: Sequence[str], output_vrs: Any,
             slopes: ctypes.Array | None = None, sloped: Sequence[str] = ()) -> None:
        """The inputs the master writes (set by the step, or read back where Python's master has set them) and the
        outputs it reads (got at the end of each step), with their value references; for linear input
        approximation the buffer the master writes the slopes of the inputs `sloped` into."""
        head = self.head
        n = len(inputs)
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        self.inputs, self.outputs = np.zeros(n), np.zeros(len(outputs))
        previous, u, u_now = (np.zeros(max(1, n)) for _ in range(3))
        slot = np.array([list(inputs).index(name) for name in sloped] or [0], dtype=np.int64)
        flags = np.array([name in sloped for name in inputs] or [False], dtype=np.int64)
        self.bound = [input_vrs, output_vrs, previous, u, u_now, slot, flags, slopes]   # what the struct points at
        head.n_in, head.n_out, head.n_slope = n, len(outputs), len(sloped) if slopes is not None else 0
        head.vr_in = ctypes.addressof(input_vrs) if n else None
        head.vr_out = ctypes.addressof(output_vrs) if len(outputs) else None
        head.previous, head.u, head.u_now = previous.ctypes.data, u.ctypes.data, u_now.ctypes.data
        head.slot, head.sloped = slot.ctypes.data, flags.ctypes.data
        head.slopes = ctypes.addressof(slopes) if head.n_slope else None
        self._args = (self.array.ctypes.data, self.inputs.ctypes.data, self.outputs.ctypes.data)

    def step(self, t: float, h: float) -> int:
        """me_step from Python's master (its inputs already in the FMU): ME_DONE or an event or failure code."""
        head = self.head
        kernel, head.inputs_in_fmu = head.inputs_in_fmu, 1
        try:
            return self._step(t, h, *self._args)
        finally:
            head.inputs_in_fmu = kernel

    def resume(self) -> int:
        """me_step again after Python handled the event it returned: the rest of the same step."""
        head = self.head
        return self._step(head.step_t, head.step_h, *self._args)

    def native_step(self, resume: Callable[[int], None], error: Callable[[int], str]) -> NativeStep:
        """The step for the native kernel: it writes `inputs` and calls me_step; `resume` finishes a step that
        returned an event (or raises its failure)."""
        self.head.inputs_in_fmu = 0
        return NativeStep(address=_address(self.lib, "me_step"), state=self.array, inputs=self.inputs,
                          outputs=self.outputs, input_names=self.input_names, output_names=self.output_names,
                          error=error, keep=self, resume=resume)

    def failure(self, code: int, component: Any, integrator: Any) -> Exception:
        """The exception for me_step's failure `code` (the struct says which FMU function or CVODE flag)."""
        head = self.head
        head.pending = 0
        if code == ME_TERMINATE:
            return component.termination(head.t)
        if code == ME_FMU_ERROR and head.fail_fn >= 0:
            fn, status, head.fail_fn = self.function_names[head.fail_fn], head.fail_status, -1
            return component.status_error(fn, int(status))
        if code == ME_CVODE_ERROR:
            integrator.t = head.t
            return integrator.error(int(head.cvode_flag), "CVode")
        return ComponentError(f"component {component.name!r}: {component.solver} stopped at t = {head.t:.12g} s "
                              f"before {head.t_end:.12g} s without an event" if code == ME_EARLY else
                              f"component {component.name!r}: the C step returned code {code}",
                              component=component.name)


class CPath:
    """MEComponent's choice between the C path and Python callbacks, and its C step: bound to the master's
    readers and writers before the first step, offered to the native kernel, its events handled in Python."""

    @property
    def integration_path(self) -> str:
        """Where the right-hand side and the step run: "C, kernel" (both in C, the native kernel calling the step),
        "C" (both in C, called from Python) or "Python" (Python callbacks)."""
        return ("C, kernel" if self._kernel_driven else "C") if self._c_path else "Python"

    @property
    def integration_note(self) -> str:
        """How this component is integrated, for the run's notes (cosim run prints them)."""
        kind = "CVODE " + self.solver.split(":")[1] if self.solver.startswith("CVODE") else f"scipy {self.solver}"
        jacobian = ", Jacobian from the FMU's directional derivatives" if self.jacobian == "fmu" else ""
        if self._c_path:
            how = "its right-hand side and step in C (me_native.c), " + (
                "the step a NativeStep of the native kernel" if self._kernel_driven else
                f"the step called back from the native kernel ({self._why_python})" if self._why_python else
                "the step called from the Python step")
        else:
            how = f"its right-hand side a Python callback into the FMU's C functions ({self._why_python})"
        return (f"model exchange {self.name}: {kind} (rtol {self.rtol:g}, atol {self.atol:g}{jacobian}) for the whole "
                f"run, {how}")

    def _python_reason(self, library: Callable[[], ctypes.CDLL | str]) -> str:
        """Why this instance's right-hand side runs as Python callbacks ("": it can run in C with `library()`)."""
        if not self.solver.startswith("CVODE"):
            return f"the scipy solver {self.solver} calls Python"
        if self.call_log is not None:
            return "the FMI call log is on: it logs each call from Python"
        found = library()
        return f"the C path is unavailable: {found}" if isinstance(found, str) else ""

    def _bind_c_path(self) -> None:
        """Before the first step (the master's readers and writers are known): the C step's inputs (held, or
        interpolated linearly from the slopes the master gives) and outputs, or the Python path for a non-Float64
        input (each step a jump, as the Python path treats it)."""
        self._c_bound = True
        if not self._c_path:
            return
        inputs = self._inputs
        if inputs.discrete:
            self._c_path, self._why_python = False, "a non-Float64 input"
            self._make_integrator()   # the same start, with Python's callbacks
            return
        outputs = [n for n in self._read_names if self.variable(n).type == "Float64" and not self._has_elements([n])]
        self._native.bind(inputs.names, self.real_vrs(inputs.names, "inputs"), outputs,
                          self.real_vrs(outputs, "outputs"), inputs.slopes, inputs.slope_names)
        if outputs:
            self._native.outputs[:] = self.get(outputs)

    def native_step(self) -> NativeStep | None:
        """The C step for the native kernel on the C path with held inputs (the scalar Float64 variables the master
        reads are its outputs; the kernel fetches others from the FMU); None otherwise, and the kernel calls
        do_step back."""
        if not getattr(self, "_initialised", False):
            return None
        if not self._c_bound:
            self._bind_c_path()
        if not self._c_path:
            return None
        if self._inputs.slopes is not None:
            self._why_python = "linear inputs: the kernel moves no slopes into a native step"
            return None
        self._kernel_driven = True
        native = self._native
        return native.native_step(self._finish_c_step, lambda code: str(native.failure(code, self, self.integrator)))

    def _finish_c_step(self, code: int) -> None:
        """The rest of a C step that returned `code`: each event handled here, the step continued in C."""
        native = self._native
        while code:
            kind = EVENTS.get(code)
            if kind is None:
                raise native.failure(code, self, self.integrator)
            try:
                self._handle_event(kind)
            except BaseException:
                native.head.pending = 0   # the step ends here (terminateSimulation, a failure)
                raise
            code = native.resume()
