"""The fast paths of an FMU: readers, writers and the stepper as C calls prepared once before the run.

Each is a FastFunction (cosim.core.component): a Python callable (initialisation, checkpoints) and the FastCall
every step makes (the interpreted step calls it, the compiled step inlines it, the native kernel calls it from C),
for FMI 2.0 and 3.0 alike (fmi3DoStep included, with its terminateSimulation and earlyReturn flags).
Value-reference and value arrays are allocated once per reader or writer; fmpy has declared the C functions'
argument types. String and Binary values, which are not C numbers, go through fmpy.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple


from cosim.core.component import Buffer, FastCall, FastFunction, Fetch, Flush, H, T
from cosim.core.errors import ComponentError, ConfigError
from cosim.core.variables import TYPES

ZERO = {"float": 0.0, "integer": 0, "enumeration": 0, "boolean": False, "string": "", "binary": b"",
        "clock": False}


class TextGet(NamedTuple):
    """The C call that gets String or Binary values (fmi2GetString, fmi3GetString, fmi3GetBinary), for the native
    kernel, which copies them (cosim/master/native/texts.py)."""

    function: int       # its address
    name: str
    instance: int
    vrs: tuple[int, ...]
    failed: Callable[[int], BaseException]   # the error of a status > 1, as the fetch through fmpy raises it


class FastPaths:
    """The fast-path half of FMUComponent (cosim.fmi.cosimulation), which provides instance, dll, is_fmi3,
    variable(), _function(), _call(), _normalised(), _offsets(), _arrays and status_error()."""

    call_log: Any = None   # the FMI call log (cosim.fmi.call_log) of this instance, set by instantiate

    def logged(self, fname: str, func: Callable[..., int]) -> Callable[..., int]:
        """The C function `fname` as given, or with the FMI call log on, through the log."""
        log = self.call_log
        return func if log is None else log.wrap(self._fmu, self.name, fname, func)

    def native_step(self) -> None:
        """None: the native kernel calls the FMU's own fmi2DoStep / fmi3DoStep (the stepper's FastCall)."""
        return None

    def call_failed(self, method: str, exc: Exception) -> ComponentError:
        """The error of an fmpy call `method` that raised exc."""
        return ComponentError(f"component {self.name!r}: {method} failed ({exc}); FMU log: {self.log_tail()}",
                              component=self.name)

    def real_vrs(self, names: Sequence[str], what: str) -> ctypes.Array:
        """The value references of Float64 variables `names` as a C array (`what` names the use in errors)."""
        vrs = []
        for n in names:
            var = self.variable(n)
            if var.type != "Float64":
                raise ConfigError(f"component {self.name!r}: {what} of {n!r} ({var.type}) "
                                  "is only supported for Float64 (Real) variables")
            vrs.append(var.vr)
        return (ctypes.c_uint * len(vrs))(*vrs)

    def _typed_vrs(self, names: Sequence[str], what: str) -> tuple[str, ctypes.Array]:
        """The one type of `names` (a reader or writer moves one type) and their value references."""
        vars_ = [self.variable(n) for n in names]
        types = sorted({v.type for v in vars_})
        if len(types) > 1:
            raise ConfigError(f"component {self.name!r}: {what} mixes the types {', '.join(types)}; "
                              "a reader or writer moves variables of one type")
        type_ = types[0] if types else "Float64"
        self._function("get" if what == "reading" else "set", type_)
        return type_, (ctypes.c_uint * len(vars_))(*(v.vr for v in vars_))

    def _slow_reader(self, type_: str, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        """String and Binary: a list refreshed through fmpy (values are Python objects, not C numbers)."""
        kind, fn, vrs = TYPES[type_].kind, self._function("get", type_), [self.variable(n).vr for n in names]
        buf: list = [ZERO[kind]] * len(names)

        def fetch() -> None:
            buf[:] = self._normalised(kind, self._call(fn, vrs))
        if self.call_log is None:     # with the FMI call log on, every call goes through the log
            name = "fmi3GetBinary" if kind == "binary" else "fmi3GetString" if self.is_fmi3 else "fmi2GetString"
            def failed(status: int) -> ComponentError:
                from fmpy.fmi1 import FMICallException   # fmpy only where FMUs run (cosim's start-up)
                return self.call_failed(fn, FMICallException(name, status))
            fetch.text_get = TextGet(ctypes.cast(getattr(self.dll, name), ctypes.c_void_p).value, name,
                                     self.instance, tuple(vrs), failed)
        return buf, fetch

    def _slow_writer(self, type_: str, names: Sequence[str]) -> tuple[Buffer, Flush]:
        fn, vrs = self._function("set", type_), [self.variable(n).vr for n in names]
        buf: list = [ZERO[TYPES[type_].kind]] * len(names)

        def flush() -> None:
            self._call(fn, vrs, list(buf))
        return buf, flush

    def _has_elements(self, names: Sequence[str]) -> bool:
        return self.is_fmi3 and any("size" in self.variable(n).extra for n in names)

    def _plan(self, names: Sequence[str], what: str) -> tuple[ctypes.Array, int, list[tuple[int, int]], dict]:
        """For names that include array elements: the distinct value references, the number of values of
        one call on all of them, (name index, position in that call) pairs, and each vr's offset."""
        self.real_vrs(names, what)
        vars_ = [self.variable(n) for n in names]
        offsets, total = self._offsets(vars_)
        places = [(i, offsets[v.vr] + v.extra.get("element", 0)) for i, v in enumerate(vars_)]
        return (ctypes.c_uint * len(offsets))(*offsets), total, places, offsets

    def _array_reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        vr, total, places, _ = self._plan(names, "reading")
        nvr = len(vr)
        buf = (ctypes.c_double * len(names))()
        scratch = (ctypes.c_double * total)()
        inst, f = self.instance, self.logged("fmi3GetFloat64", self.dll.fmi3GetFloat64)

        def fetch() -> None:
            st = f(inst, vr, nvr, scratch, total)
            if st > 1:
                raise self.status_error("fmi3GetFloat64", st)
            for i, p in places:
                buf[i] = scratch[p]
        return buf, fetch

    def _array_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        vr, total, places, offsets = self._plan(names, "writing")
        nvr = len(vr)
        buf = (ctypes.c_double * len(names))()
        scratch = (ctypes.c_double * total)()
        arrays = [(offsets[a], offsets[a] + len(values), values) for a, values in self._arrays.items()
                  if a in offsets]
        inst, f = self.instance, self.logged("fmi3SetFloat64", self.dll.fmi3SetFloat64)

        def flush() -> None:
            for start, end, values in arrays:
                scratch[start:end] = values
            for i, p in places:
                scratch[p] = buf[i]
            st = f(inst, vr, nvr, scratch, total)
            if st > 1:
                raise self.status_error("fmi3SetFloat64", st)
            for start, end, values in arrays:
                values[:] = scratch[start:end]
        return buf, flush

    def _typed_call(self, verb: str, type_: str, vr: ctypes.Array) -> tuple[Buffer, FastFunction]:
        """A buffer of the type's C values and one fmi2/fmi3 Get or Set call moving all of them."""
        info = TYPES[type_]
        fname = f"fmi3{verb}{info.call3}" if self.is_fmi3 else f"fmi2{verb}{info.call2}"
        n = len(vr)
        buf = ((info.c3 if self.is_fmi3 else info.c2) * n)()
        arrays = (ctypes.addressof(vr), n, ctypes.addressof(buf)) + ((n,) if self.is_fmi3 else ())
        void, size = ctypes.c_void_p, ctypes.c_size_t
        sizes = (void, size, void, size) if self.is_fmi3 else (void, size, void)
        call = ctypes.CFUNCTYPE(ctypes.c_int, void, *sizes)(ctypes.cast(getattr(self.dll, fname), void).value)
        return buf, self._fast_call(call, (self.instance, *arrays), fname, keep=(vr, buf))

    def reader(self, names: Sequence[str]) -> tuple[Buffer, Fetch]:
        """A typed C buffer (one type per reader) refreshed by one call; String and Binary: a list."""
        if self._has_elements(names):
            return self._array_reader(names)
        type_, vr = self._typed_vrs(names, "reading")
        if not TYPES[type_].numeric:
            return self._slow_reader(type_, names)
        return self._typed_call("Get", type_, vr)

    def writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        """A typed C buffer (one type per writer) pushed by one call; String and Binary: a list."""
        if self._has_elements(names):
            return self._array_writer(names)
        type_, vr = self._typed_vrs(names, "writing")
        if not TYPES[type_].numeric:
            return self._slow_writer(type_, names)
        return self._typed_call("Set", type_, vr)

    def stepper(self) -> Any:
        """do_step(t, h) as one C call (a FastFunction, inlined by the compiled step); Discard, Error and Fatal
        raise through status_error, FMI 3.0's terminateSimulation and earlyReturn through _step_flags."""
        inst = self.instance
        if not self.is_fmi3:
            return self._fast_call(self.dll.fmi2DoStep, (inst, T, H, 1), "fmi2DoStep")
        # terminateSimulation and earlyReturn (fmi3Boolean: one byte each) side by side in one 16-bit word, so
        # a single load after each step tells whether either is set
        event, pair, last = ctypes.c_bool(), ctypes.c_uint16(), ctypes.c_double()
        terminate, early = ctypes.c_bool.from_buffer(pair, 0), ctypes.c_bool.from_buffer(pair, 1)

        def on_flag(t: float, h: float) -> None:
            self._step_flags(t, h, terminate.value, early.value, last.value)
        # fmpy's prototypes convert every pointer argument on every call (0.8 us for fmi3DoStep's four); the same
        # functions through prototypes of plain addresses take integers (FastCall.keep holds what they point to)
        void = ctypes.c_void_p
        do_step = ctypes.CFUNCTYPE(ctypes.c_int, void, ctypes.c_double, ctypes.c_double, ctypes.c_int, void, void,
                                   void, void)(ctypes.cast(self.dll.fmi3DoStep, void).value)
        base = ctypes.addressof(pair)
        addresses = (ctypes.addressof(event), base, base + 1, ctypes.addressof(last))
        return self._fast_call(do_step, (inst, T, H, 1, *addresses), "fmi3DoStep", flags=(pair,),
                               on_flag=on_flag, keep=(event, pair, last))

    def _fast_call(self, func: Any, args: tuple, name: str, flags: tuple = (),
                   on_flag: Callable[[float, float], None] | None = None, keep: tuple = ()) -> FastFunction:
        """The FastCall and, for the interpreted path, a Python function doing the same: call, check the status,
        test the flags. T and H in `args` stand for the call's (t, h). With the FMI call log on: the Python
        function alone, calling through the log (the compiled step calls it, the native kernel calls it back)."""
        fast = FastCall(func, args, name, flags, on_flag, keep)
        func = self.logged(name, func)
        status_error = self.status_error
        if T in args:   # (..., T, H, ...): the step's time and step size in that place
            i = args.index(T)
            before, after = args[:i], args[i + 2:]

            def call(t: float, h: float) -> None:
                st = func(*before, t, h, *after)
                if st > 1:
                    raise status_error(name, st)
                if on_flag is not None and any(f.value for f in flags):
                    on_flag(t, h)
        else:
            def call() -> None:
                st = func(*args)
                if st > 1:
                    raise status_error(name, st)
        if self.call_log is None:
            return FastFunction(call, fast)
        call.keep = keep   # what the integer arguments point to, alive with the call
        return call

    def _step_flags(self, t: float, h: float, terminate: bool, early: bool, last: float) -> None:
        """fmi3DoStep's terminateSimulation and earlyReturn. The FMU is instantiated with
        earlyReturnAllowed = false, so it may stop before t + h only when it ends the simulation; then the run
        ends at lastSuccessfulTime (else at t + h), where the FMU's values are."""
        if terminate:
            raise self.termination(last if early and last < t + h else t + h)
        raise ComponentError(f"component {self.name!r}: fmi3DoStep returned early (earlyReturn = true, "
                             f"lastSuccessfulTime = {last:.12g} s) although the importer did not allow early "
                             f"return (earlyReturnAllowed = false); FMU log: {self.log_tail()}", component=self.name)

    def derivative_writer(self, names: Sequence[str]) -> tuple[Buffer, Flush]:
        if not self.can_interpolate_inputs or self.is_fmi3:
            raise ComponentError(f"component {self.name!r} cannot interpolate inputs "
                                 f"({'FMI 3.0 co-simulation has no input-derivative call' if self.is_fmi3 else 'canInterpolateInputs is false'})")
        vr = self.real_vrs(names, "input derivatives")
        n = len(names)
        buf = (ctypes.c_double * n)()
        order = (ctypes.c_int * n)(*([1] * n))
        void = ctypes.c_void_p
        call = ctypes.CFUNCTYPE(ctypes.c_int, void, void, ctypes.c_size_t, void, void)(
            ctypes.cast(self.dll.fmi2SetRealInputDerivatives, void).value)
        args = (self.instance, ctypes.addressof(vr), n, ctypes.addressof(order), ctypes.addressof(buf))
        return buf, self._fast_call(call, args, "fmi2SetRealInputDerivatives", keep=(vr, order, buf))
