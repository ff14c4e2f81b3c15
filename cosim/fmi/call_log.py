"""The FMI call log: every call into an FMU (FMI 2.0 and 3.0, co-simulation and model exchange) as one line with
its arguments and status, in the line format of FMPy's `fmi_call_logger`:

    fmi2DoStep(c=plant, currentCommunicationPoint=0.0, communicationStepSize=0.001, noSetFMUStatePriorToCurrentPoint=1) -> OK

The instance is written by its name instead of its address, so two runs of a scenario give the same log; array
arguments are written whole, output arguments with the values the FMU returned.

This module is the one choke point: calls made through fmpy pass `CallLog.watch` (which routes the fmpy
instance's single call method through `record`), and the fast paths that call the FMU's C functions themselves
(cosim.fmi.fast_calls, the model-exchange right-hand side) wrap them with `CallLog.wrap`. With the log on, those
fast paths are plain Python calls, so the compiled step calls them and the native kernel calls those components
back from C: the log is the same on every executor. `recording(path)` turns the log on for the FMUs instantiated
inside it.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")   # as FMPy writes them

_active: CallLog | None = None


def active() -> CallLog | None:
    """The call log FMUs instantiated now write to, or None."""
    return _active


@contextmanager
def recording(path: str | Path) -> Iterator[CallLog]:
    """Log every FMI call of the FMUs instantiated inside the block to the text file `path`."""
    global _active
    Path(path).parent.mkdir(parents=True, exist_ok=True)   # beside a CSV not written yet (a run without one)
    with open(path, "w", encoding="utf-8") as stream:
        previous, _active = _active, CallLog(stream)
        try:
            yield _active
        finally:
            _active = previous


class CallLog:
    """Writes one line per FMI call to a text stream."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self._handles: dict[int, str] = {}

    def handle(self, address: int) -> str:
        """An opaque pointer (an FMU state) as `#n`, numbered in the order the log first shows it: the same in
        every run, and a state's get, set and free lines name it alike."""
        return self._handles.setdefault(address, f"#{len(self._handles) + 1}")

    def watch(self, fmu: Any, name: str) -> None:
        """Route every call the fmpy FMU object `fmu` makes (its `_call`: fmpy 0.3.x calls each FMI function
        through it, with the C function's argument names and types in `_functions`) through this log."""
        call, functions = fmu._call, fmu._functions

        def logged(fname: str, *args: Any) -> Any:
            f = functions[fname]
            try:
                res = call(fname, *args)
            except Exception as exc:
                status = getattr(exc, "status", None)
                if status is not None:
                    self.record(name, fname, f, args, status)
                raise
            self.record(name, fname, f, args, res)
            return res
        fmu._call = logged

    def wrap(self, fmu: Any, name: str, fname: str, func: Callable[..., int]) -> Callable[..., int]:
        """`func` (the C function `fname` of the fmpy FMU object `fmu`, or a prototype of it taking addresses as
        integers) as a Python function that records each call."""
        f = fmu._functions[fname]

        def logged(*args: Any) -> int:
            res = func(*args)
            self.record(name, fname, f, args, res)
            return res
        return logged

    def record(self, name: str, fname: str, f: Any, args: tuple, res: Any) -> None:
        """One line: `fname(arg=value, ...) -> status` (for a function returning a pointer: the instance)."""
        names = f.argnames
        parts = [f"{n}={_value(self, name, t, v, args, names, i)}"
                 for i, (n, t, v) in enumerate(zip(names, f.argtypes, args))]
        line = f"{fname}({', '.join(parts)})"
        if f.restype is ctypes.c_int:
            line += " -> " + (STATUS[res] if 0 <= res < len(STATUS) else str(res))
        elif f.restype is ctypes.c_void_p:
            line += " -> " + (name if res else "NULL")
        self.stream.write(line + "\n")


def _is_size(name: str) -> bool:
    """nvr, nx, ni, nValueReferences, nValues, nContinuousStates ...: the length of the arrays around it."""
    return name in ("nvr", "nx", "ni", "nz") or (name[:1] == "n" and name[1:2].isupper())


def _count(args: tuple, i: int, names: list[str]) -> int | None:
    """How many values the pointer argument i points to: the next size argument, else the one before it (fmi2's
    values follow nvr); None for a pointer to one value (an output flag, lastSuccessfulTime)."""
    sizes = [j for j, n in enumerate(names) if _is_size(n)]
    after, before = [j for j in sizes if j > i], [j for j in sizes if j < i]
    j = after[0] if after else before[-1] if before else None
    if j is None:
        return None
    n = args[j]
    return int(getattr(n, "value", n))


def _value(log: CallLog, name: str, t: Any, v: Any, args: tuple, names: list[str], i: int) -> str:
    if i == 0 and t is ctypes.c_void_p:
        return name                      # the instance: its name, not its address
    if isinstance(v, ctypes.c_void_p):
        v = v.value
    if isinstance(v, ctypes._CFuncPtr):
        return "<callback>" if v else "NULL"
    if v is None:
        return "NULL"
    if t is ctypes.c_void_p:
        return log.handle(v)             # an FMU state
    if isinstance(t, type) and issubclass(t, ctypes._Pointer):
        target = t._type_
        if issubclass(target, ctypes.Structure):
            obj = v._obj if hasattr(v, "_obj") else ctypes.cast(v, t).contents
            return type(obj).__name__ + "(" + ", ".join(   # pointers (an environment) vary from run to run
                f"{k}={'<pointer>' if ft is ctypes.c_void_p and getattr(obj, k) else _scalar(getattr(obj, k))}"
                for k, ft in obj._fields_) + ")"
        n = _count(args, i, names)
        values = _array(v, target, 1 if n is None else n)
        if target is ctypes.c_void_p:    # where the FMU writes a state
            values = [log.handle(x) if x else "NULL" for x in values]
        return _scalar(values[0]) if n is None else "[" + ", ".join(map(_scalar, values)) + "]"
    return _scalar(v)


def _array(v: Any, target: Any, n: int) -> list:
    if isinstance(v, int):               # a fast path's address
        return list((target * n).from_address(v))
    if hasattr(v, "_obj"):               # byref(x)
        v = v._obj
    if hasattr(v, "__len__"):
        return list(v)[:n]
    if hasattr(v, "value"):
        return [v.value]
    return list(ctypes.cast(v, ctypes.POINTER(target))[:n])


def _scalar(v: Any) -> str:
    if isinstance(v, str) and v[:1] == "#" or v == "NULL":
        return v
    if isinstance(v, ctypes._CFuncPtr):
        return "<callback>" if v else "NULL"
    v = getattr(v, "value", v)
    if isinstance(v, bytes):
        return '"' + v.decode("utf-8", "replace") + '"'
    if isinstance(v, str):
        return '"' + v + '"'
    return "NULL" if v is None else str(v)
