"""CompiledComponent: a Python component whose step is a numba-compiled C function over float64 arrays.

A compiled component is its plain Python reference class (the readable one, same variables, same parameters)
with the storage and the step replaced:

- `inputs` and `outputs` are float64 arrays, one entry per declared input and output (declaration order);
- `state` is a float64 array the subclass fills in exit_initialization: the parameters its step reads, the
  constants derived from them (computed in Python by the reference's own helpers), and the dynamic state.
  Slot 0 holds the array's length, so that the C function can view the pointer as an array of that size;
- the step is a numba `cfunc` with the signature int32(t, h, double *state, double *inputs, double *outputs),
  returning 0 or an error code >= 2 (`ERRORS`). `do_step` calls that C function through ctypes and the
  compiled master step calls it directly (a FastCall), so every path runs the same machine code: the native
  kernel of issue 14 gets it as a NativeStep (cosim.core.native).

get/set/reader/writer/get_state/set_state all work on the same arrays. A parameter the step reads (`LIVE`)
can be set during a run (events) and is written into its state slot; constants derived from parameters are
computed once in exit_initialization, as in the Python reference.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numba import types

from cosim.core.codegen import compile_function
from cosim.core.component import Buffer, Fetch, FastCall, FastFunction, Flush, H, T
from cosim.core.errors import ComponentError, CosimError
from cosim.core.native import NativeStep
from cosim.core.python_component import PythonComponent
from cosim.core.variables import convert

# int32_t step(double t, double h, double *state, const double *inputs, double *outputs)
STEP_SIGNATURE = types.int32(types.float64, types.float64, types.CPointer(types.float64),
                             types.CPointer(types.float64), types.CPointer(types.float64))
STEP_PROTOTYPE = ctypes.PYFUNCTYPE(ctypes.c_int32, ctypes.c_double, ctypes.c_double, ctypes.c_void_p,
                                   ctypes.c_void_p, ctypes.c_void_p)   # keeps the GIL: cheaper than CFUNCTYPE
SIZE = 0          # state[SIZE] = len(state)


def _view(array: np.ndarray, start: int = 0, n: int | None = None) -> ctypes.Array:
    """A ctypes double array over array[start:start + n] (the same memory: items read and written as floats)."""
    n = len(array) - start if n is None else n
    view = (ctypes.c_double * n).from_address(array.ctypes.data + 8 * start)
    view.array = array               # the memory lives as long as the view
    return view


class CompiledComponent(PythonComponent):
    """Put it before the Python reference class: `class XCompiled(CompiledComponent, X)`, which names X its
    plain variant (and X names XCompiled in its compiled_variant: cosim.formats.variants)."""

    kernel: ClassVar[Any]                    # the numba cfunc of the step
    LIVE: ClassVar[Mapping[str, int]] = {}   # parameter -> state slot, for parameters the step reads
    ERRORS: ClassVar[Mapping[int, str]] = {}
    _functions: ClassVar[dict[int, Any]] = {}   # cfunc address -> its ctypes function (one per kernel)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        plain = cls.__mro__[cls.__mro__.index(CompiledComponent) + 1]
        cls.plain_variant = f"{plain.__module__}:{plain.__qualname__}"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.input_names = tuple(self.inputs())
        self.output_names = tuple(self.outputs())
        self._where = {**{n: ("i", k) for k, n in enumerate(self.input_names)},
                       **{n: ("o", k) for k, n in enumerate(self.output_names)}}
        self._inputs = np.array([float(self.variables[n].start) for n in self.input_names])
        self._outputs = np.array([float(self.variables[n].start) for n in self.output_names])
        for n in self._where:            # the arrays hold inputs and outputs: no stale attribute copies
            del self.__dict__[n]
        self._state = np.zeros(1)
        self._mutable = 1                # state[:_mutable] changes during a run (get_state copies it)
        self._initialized = False

    # storage -------------------------------------------------------------------------------------
    def _install(self, state: np.ndarray, mutable: int | None = None) -> None:
        """Make `state` the component's state (in exit_initialization): slot 0 gets its length."""
        state = np.ascontiguousarray(state, dtype=np.float64)
        state[SIZE] = len(state)
        self._state = state
        self._mutable = len(state) if mutable is None else mutable
        self._args = (state.ctypes.data, self._inputs.ctypes.data, self._outputs.ctypes.data)
        address = self.kernel.address
        if address not in self._functions:
            self._functions[address] = STEP_PROTOTYPE(address)
        self._c = self._functions[address]
        self._initialized = True

    def _array(self, name: str) -> tuple[np.ndarray, int] | None:
        where = self._where.get(name)
        if where is None:
            return None
        return (self._inputs if where[0] == "i" else self._outputs), where[1]

    def get(self, names: Sequence[str]) -> list:
        out = []
        for n in names:
            slot = self._array(n)
            out.append(float(slot[0][slot[1]]) if slot else getattr(self, self.variable(n).name))
        return out

    def set(self, values: Mapping[str, Any]) -> None:
        for n, v in values.items():
            v = convert(v, self.variable(n), bounds=False)
            slot = self._array(n)
            if slot:
                slot[0][slot[1]] = v
                continue
            setattr(self, n, v)
            if self._initialized and n in self.LIVE:
                self._state[self.LIVE[n]] = float(v)

    def _contiguous(self, names: Sequence[str]) -> tuple[np.ndarray, int] | None:
        """(array, first index) when `names` are consecutive entries of one array, else None."""
        slots = [self._array(n) for n in names]
        if not names or not all(slots) or any(s[0] is not slots[0][0] for s in slots):
            return None
        first = slots[0][1]
        return (slots[0][0], first) if [s[1] for s in slots] == list(range(first, first + len(names))) else None

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        for n in names:
            self.variable(n)
        run = self._contiguous(names)
        if run is not None:                   # the buffer is the outputs themselves: nothing to copy
            return _view(run[0], run[1], len(names)), _nothing
        buf = [0.0] * len(names)
        env = {"b": buf, "c": self, "ci": _view(self._inputs) if len(self._inputs) else None,
               "co": _view(self._outputs) if len(self._outputs) else None}
        lines = []
        for k, n in enumerate(names):
            slot = self._where.get(n)
            lines.append(f"b[{k}] = c.{n}" if slot is None else f"b[{k}] = c{slot[0]}[{slot[1]}]")
        return buf, compile_function("fetch", [], lines, env)

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        for n in names:
            self.variable(n)
        run = self._contiguous(names)
        if run is not None and run[0] is self._inputs:
            return _view(self._inputs, run[1], len(names)), _nothing
        buf = [0.0] * len(names)
        env = {"b": buf, "c": self, "ci": _view(self._inputs) if len(self._inputs) else None}
        lines = []
        for k, n in enumerate(names):
            slot = self._where.get(n)
            lines.append(f"ci[{slot[1]}] = b[{k}]" if slot and slot[0] == "i" else f"c.set({{{n!r}: b[{k}]}})")
        return buf, compile_function("flush", [], lines, env)

    # stepping -----------------------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        code = self._c(t, h, *self._args)
        if code:
            raise self.status_error("step", code)

    def stepper(self) -> FastFunction:
        """do_step, with the C call the compiled master step makes directly."""
        fast = FastCall(self._c, (T, H, *self._args), "step", keep=(self._state, self._inputs, self._outputs))
        return FastFunction(self.do_step, fast)

    def native_step(self) -> NativeStep:
        return NativeStep(address=self.kernel.address, state=self._state, inputs=self._inputs,
                          outputs=self._outputs, input_names=self.input_names, output_names=self.output_names,
                          error=self.error_message, keep=self.kernel)

    def error_message(self, code: int) -> str:
        return self.ERRORS.get(code, f"the compiled step returned error code {code}")

    def status_error(self, function: str, status: int) -> CosimError:
        return ComponentError(f"component {self.name!r}: {self.error_message(status)}", component=self.name)

    # state --------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        params = {n: getattr(self, n) for n, v in self.variables.items() if v.causality == "parameter"}
        return (self._state[:self._mutable].copy(), self._inputs.copy(), self._outputs.copy(), params)

    def set_state(self, state: Any) -> None:
        head, inputs, outputs, params = state
        self._state[:len(head)] = head       # in place: the C function and the kernel keep their pointers
        self._inputs[:] = inputs
        self._outputs[:] = outputs
        self.__dict__.update(params)


def _nothing() -> None:
    """Fetch or flush of a buffer that is the component's own array."""
