"""The finite check of a component's float outputs (interpreted step, compiled step, native kernel): it tests one
sum per component, so finite outputs whose sum overflows (1e308 + 1e308) must not fail the run, and a value
that is not finite is named."""
from __future__ import annotations

import pytest

from cosim.core.errors import ComponentError
from cosim.core.experiment import Experiment
from cosim.core.python_component import PythonComponent
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution

WAYS = ("native", "compiled", "interpreted")
BIG = 1e308


class Twin(PythonComponent):
    """y = u, z = k u: the Python counterpart of tests/fmus/twin."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "input", 0.0)
        self.declare("k", "parameter", 1.0)
        self.declare("y", "output", 0.0)
        self.declare("z", "output", 0.0)

    def exit_initialization(self) -> None:
        self.do_step(0.0, 0.0)

    def do_step(self, t: float, h: float) -> None:
        self.y, self.z = self.u, self.k * self.u


class Switch(PythonComponent):
    """u = 0 until t = 0.02 s, then 1e308: the outputs downstream become large during the run, not at its start."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare("u", "output", 0.0)

    def do_step(self, t: float, h: float) -> None:
        self.u = BIG if t + h > 0.02 + 1e-12 else 0.0


def _run(system: System, way: str, tmp_path) -> tuple[list[list[str]], str | None, list[str]]:
    csv = tmp_path / f"{way}.csv"
    experiment = Experiment(start=0.0, stop=0.05, step=0.01, native=way == "native")
    execution = Execution(system, experiment, csv=csv, keep=False, debug=way == "interpreted")
    try:
        execution.execute()
        error = None
    except ComponentError as exc:
        error = str(exc)
    notes = [n for n in execution.result.notes if n.startswith("native stepping")]
    return [line.split(",") for line in csv.read_text().splitlines()], error, notes


def _make(kind: str, build_test_fmu, k: float) -> System:
    system = System()
    system.add(Switch("s"))
    if kind == "fmu":
        system.add(FMUComponent("p", build_test_fmu("twin", "2.0"), parameters={"k": k}))
    else:
        twin = Twin("p")
        twin.set({"k": k})
        system.add(twin)
    system.connect("s.u", "p.u")
    return system


@pytest.mark.parametrize("kind", ["fmu", "python"])
@pytest.mark.parametrize("way", WAYS)
def test_finite_outputs_whose_sum_overflows_are_finite(build_test_fmu, tmp_path, kind, way):
    rows, error, notes = _run(_make(kind, build_test_fmu, 1.0), way, tmp_path)
    assert error is None
    assert rows[0] == ["time", "s.u", "p.y", "p.z"] and len(rows) == 7
    assert [float(r[3]) for r in rows[1:]] == [0.0, 0.0, 0.0, BIG, BIG, BIG]
    assert all(r[2] == r[3] for r in rows[1:])
    if way == "native" and kind == "fmu":
        assert notes == ["native stepping: p in C; s called back from C"]    # the kernel's own check ran


@pytest.mark.parametrize("kind", ["fmu", "python"])
@pytest.mark.parametrize("way", WAYS)
def test_the_output_that_is_not_finite_is_named(build_test_fmu, tmp_path, kind, way):
    """k = 10: z = 1e309 is inf, y = 1e308 is not: the message names z only, at the step it happened."""
    rows, error, _ = _run(_make(kind, build_test_fmu, 10.0), way, tmp_path)
    assert error is not None and "component 'p' produced a non-finite value: z = inf" in error
    assert "y =" not in error and "t = 0.02 s" in error
    assert len(rows) == 4          # the header and the rows before the failing step
