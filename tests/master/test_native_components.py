"""Components that offer a NativeStep (their step as a C function over their own arrays) are called by the kernel
directly, between FMUs, and give the bytes of the Python step; a nonzero return is the component's error.

The component here is a first-order lag written in C and compiled by the test (ctypes), with the Python contract
on the same arrays, as the contract in cosim/core/native.py asks.
"""
from __future__ import annotations

import ctypes
import math
import subprocess
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest

from cosim.core.component import Component
from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.core.native import NativeStep
from cosim.core.system import System
from cosim.core.variables import Variable
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution

LAG = r"""
#include <stdint.h>
/* state: T, the time from which it fails, x;  x' = (u - x) / T, explicit Euler;  y = x */
int32_t lag_step(double t, double h, double *s, const double *u, double *y) {
    if (t >= s[1]) return 3;
    s[2] = s[2] + h * (u[0] - s[2]) / s[0];
    y[0] = s[2];
    return 0;
}
"""
PROTOTYPE = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p)


@pytest.fixture(scope="module")
def lag_step(tmp_path_factory):
    d = tmp_path_factory.mktemp("clag")
    (d / "lag.c").write_text(LAG)
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", str(d / "lag.c"), "-o", str(d / "lag.so")], check=True)
    lib = ctypes.CDLL(str(d / "lag.so"))
    return lib, ctypes.cast(lib.lag_step, ctypes.c_void_p).value


class CLag(Component):
    """The lag with its step in C; get/set/reader/writer/do_step work on the arrays the kernel uses."""

    def __init__(self, name: str, step: tuple[Any, int], T: float = 0.05, fail_at: float = math.inf) -> None:
        self.name = name
        self._lib, self._address = step
        self._c = PROTOTYPE(self._address)
        self._vars = {"u": Variable("u", 0, causality="input"), "y": Variable("y", 1, causality="output"),
                      "T": Variable("T", 2, causality="parameter", variability="tunable")}
        self.state = np.array([T, fail_at, 0.0])
        self.u_array, self.y_array = np.zeros(1), np.zeros(1)
        self._where = {"u": (self.u_array, 0), "y": (self.y_array, 0), "T": (self.state, 0)}

    @property
    def variables(self) -> dict[str, Variable]:
        return self._vars

    def get(self, names: Sequence[str]) -> list:
        return [float(self._where[n][0][self._where[n][1]]) for n in names]

    def set(self, values: Mapping[str, Any]) -> None:
        for n, v in values.items():
            a, j = self._where[n]
            a[j] = v

    def reader(self, names: Sequence[str]):
        buf = [0.0] * len(names)

        def fetch() -> None:
            buf[:] = self.get(names)
        return buf, fetch

    def writer(self, names: Sequence[str]):
        buf = [0.0] * len(names)

        def flush() -> None:
            self.set(dict(zip(names, buf)))
        return buf, flush

    def do_step(self, t: float, h: float) -> None:
        code = self._c(t, h, self.state.ctypes.data, self.u_array.ctypes.data, self.y_array.ctypes.data)
        if code:
            raise ComponentError(f"component {self.name!r}: {self.error(code)}", component=self.name)

    def error(self, code: int) -> str:
        return f"the lag failed (code {code})"

    def native_step(self) -> NativeStep:
        return NativeStep(self._address, self.state, self.u_array, self.y_array, ("u",), ("y",), self.error,
                          keep=self._lib)


def _run(make, tmp_path, way: str, algorithm: str = "gauss-seidel", **options):
    csv = tmp_path / f"{way}.csv"
    experiment = Experiment(0.0, 0.3, 0.01, algorithm=algorithm, native=way == "native")
    execution = Execution(make(), experiment, csv=csv, keep=False,
                          debug=way == "interpreted", **options)
    try:
        execution.execute()
        error = None
    except ComponentError as exc:
        error = str(exc)
    return csv.read_bytes(), execution.result.notes, error


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_native_component_between_fmus_gives_the_python_step_s_bytes(build_test_fmu, lag_step, tmp_path,
                                                                       algorithm):
    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0, "T": 0.1}))
        system.add(CLag("c", lag_step), step_multiplier=2)
        system.add(FMUComponent("g", build_test_fmu("gain", "3.0"), parameters={"k": -0.5}))
        system.connect("a.y", "c.u", gain=3.0, offset=0.5)
        system.connect("c.y", "g.u")
        system.connect("g.y", "a.u")
        return system
    runs = {way: _run(make, tmp_path, way, algorithm) for way in ("native", "compiled", "interpreted")}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    assert "native stepping: a, c, g in C" in runs["native"][1]
    last = runs["native"][0].decode().splitlines()[-1].split(",")
    assert float(last[2]) != 0.0                 # c.y moved


def test_a_native_component_s_error_code_is_its_error(build_test_fmu, lag_step, tmp_path):
    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0}))
        system.add(CLag("c", lag_step, fail_at=0.125))
        system.connect("a.y", "c.u")
        return system
    runs = {way: _run(make, tmp_path, way) for way in ("native", "compiled", "interpreted")}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    errors = {r[2] for r in runs.values()}
    assert errors == {"component 'c': the lag failed (code 3) at t = 0.13 s (step 13 of 30)"}
    assert runs["native"][0].count(b"\n") == 15          # header, t = 0 .. 0.13 (the end of step 12)


def test_events_on_a_native_component_reach_its_arrays(build_test_fmu, lag_step, tmp_path):
    from cosim.master.manipulators import Event

    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "3.0"), parameters={"y0": 1.0}))
        system.add(CLag("c", lag_step))
        system.connect("a.y", "c.u")
        return system
    events = [Event(0.1, {"c.T": 0.5}), Event(0.2, {"c.T": 0.01}, duration=0.05)]
    runs = {way: _run(make, tmp_path, way, events=events) for way in ("native", "compiled")}
    assert runs["native"][0] == runs["compiled"][0]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_python_component_called_back_reads_a_native_component(build_test_fmu, lag_step, tmp_path, algorithm):
    from pycomps import Gain

    def make() -> System:
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0, "T": 0.1}))
        system.add(CLag("c", lag_step))
        system.add(Gain("g"), step_multiplier=2)
        system.add(FMUComponent("b", build_test_fmu("first_order_lag", "3.0"), parameters={"T": 0.02}))
        system.connect("a.y", "c.u")
        system.connect("c.y", "g.u")
        system.connect("g.y", "b.u")
        system.connect("b.y", "a.u", gain=-0.5)
        return system
    runs = {way: _run(make, tmp_path, way, algorithm) for way in ("native", "compiled", "interpreted")}
    assert runs["native"][0] == runs["compiled"][0] == runs["interpreted"][0]
    assert "native stepping: a, c, b in C; g called back from C" in runs["native"][1]
