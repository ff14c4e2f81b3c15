"""Each op of the step plan (cosim/master/plan.py) has the same effect on every executor: the interpreted step, the
compiled step and the native kernel run the same slice of the plan's ops and leave the same values, against the
value the op is defined to produce; a call's status is judged by the status handling its op carries, alike on all
three. The end-to-end byte-identity of whole runs is in test_step_equivalence.py and tests/app/test_compiled_native.py.
"""
from __future__ import annotations

import math

import pytest
from pycomps import Gain

from cosim.core.errors import ComponentError, SimulationTerminated
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.mapping import RenamedComponent
from cosim.master.algorithm import ordered
from cosim.master.compiled_step import compile_step
from cosim.master.execution import Execution
from cosim.master.failures import StepFailures
from cosim.master.native import NativeRun
from cosim.master.plan import Check, Fetch, Flush, LinearMove, Move, Step, StepPlan
from cosim.master.step import interpreted_step

EXECUTORS = ("interpreted", "compiled", "native")
H = 0.01


def _execution(build_test_fmu, linear: bool = False, algorithm: str = "gauss-seidel", crasher_mode: int = 0,
               wrapper: type | None = None) -> Execution:
    """a (FMU) -> g (Python) -> b (FMU), b -> a: every kind of op, fast calls and Python ones."""
    system = System()
    system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"T": 0.05, "y0": 1.0}))
    system.add(Gain("g"))
    if crasher_mode:
        inner = FMUComponent("b", build_test_fmu("crasher", "2.0"), parameters={"mode": crasher_mode,
                                                                                 "fail_time": H / 2})
        system.add(wrapper(inner, {}) if wrapper else inner)
    else:
        system.add(FMUComponent("b", build_test_fmu("first_order_lag", "2.0"), parameters={"T": 0.02, "K": -0.8}))
    system.connect("a.y", "g.u", gain=2.5, offset=-0.25)
    system.connect("g.y", "b.u")
    system.connect("b.y", "a.u")
    experiment = Experiment(start=0.0, stop=1.0, step=H, algorithm=algorithm,
                            input_approximation="linear" if linear else "zoh")
    ex = Execution(system, experiment, keep=False)
    ex.initialize()
    return ex


def _run(ex: Execution, ops: list, how: str, k: int = 0) -> StepFailures:
    """The slice `ops` of the plan at base step k, on one executor."""
    plan = ex.algorithm.step_plan
    sub = StepPlan(t0=plan.t0, h=plan.h, components=plan.components, ops=ops, slots=plan.slots)
    failures = StepFailures(sub)
    if how == "native":
        run = NativeRun(sub, failures)
        run.attach(ex.recorder)
        run.run(k, k + 1)
    else:
        (interpreted_step if how == "interpreted" else compile_step)(sub, failures)(k)
    return failures


def _ops(ex: Execution, kind: type, component: str) -> list:
    plan = ex.algorithm.step_plan
    index = next(c.index for c in plan.components if c.name == component)
    return [op for op in plan.ops if type(op) is kind and op.comp == index]


@pytest.mark.parametrize("how", EXECUTORS)
@pytest.mark.parametrize("into", ["g", "b"], ids=["into-a-python-list", "into-an-fmu-buffer"])
def test_a_move_writes_the_converted_source_value(build_test_fmu, how, into):
    ex = _execution(build_test_fmu)
    try:
        (move,) = _ops(ex, Move, into)
        move.src[move.src_index] = 0.7
        move.dst[move.dst_index] = 0.0
        _run(ex, [move], how)
        expected = 0.7 * 2.5 - 0.25 if into == "g" else 0.7
        assert move.dst[move.dst_index] == expected
    finally:
        ex.finish(ok=False)


@pytest.mark.parametrize("how", EXECUTORS)
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_linear_move_writes_the_value_its_derivative_and_the_history(build_test_fmu, how, algorithm):
    """Gauss-Seidel: b's source g is fetched before b's move, so b interpolates from its value at t (the previous
    value moved); a's source b is fetched after a's move: a extrapolates from the new value. Jacobi: both extrapolate."""
    ex = _execution(build_test_fmu, linear=True, algorithm=algorithm)
    try:
        moves = [m for name in ("a", "b") for m in _ops(ex, LinearMove, name)]
        assert [m.source_ahead for m in moves] == ([False, True] if algorithm == "gauss-seidel" else [False, False])
        for m, (v, before) in zip(moves, [(0.25, 0.75), (-1.5, 0.5)]):
            m.src[m.src_index], m.previous[m.dst_index] = v, before
        _run(ex, moves, how)
        for m, (v, before) in zip(moves, [(0.25, 0.75), (-1.5, 0.5)]):
            j = m.dst_index
            assert (m.dst[j], m.derivative[j], m.previous[j]) == (before if m.source_ahead else v,
                                                                 (v - before) / H, v)
    finally:
        ex.finish(ok=False)


@pytest.mark.parametrize("how", EXECUTORS)
def test_flush_step_and_fetch_reach_the_fmu_and_come_back(build_test_fmu, how):
    """b = first_order_lag (T = 0.02 s, K = -0.8, y0 = 0): after its input is set to u and one step of H, its output
    is the exact lag response K u (1 - exp(-H / T)) to the precision of its integrator, and the fetch brings it."""
    ex = _execution(build_test_fmu)
    try:
        comp = ex.system.component("b")
        (flush,), (step,), (fetch,) = _ops(ex, Flush, "b"), _ops(ex, Step, "b"), _ops(ex, Fetch, "b")
        (move,) = _ops(ex, Move, "b")
        move.dst[move.dst_index] = 0.5
        _run(ex, [flush], how)
        assert comp.get(["u"]) == [0.5]
        _run(ex, [step], how)
        y = comp.get(["y"])[0]
        assert y == pytest.approx(-0.8 * 0.5 * (1 - math.exp(-H / 0.02)), rel=1e-3)
        fetch.read.buffer[0] = 0.0
        _run(ex, [fetch], how)
        assert fetch.read.buffer[0] == y
    finally:
        ex.finish(ok=False)


@pytest.mark.parametrize("how", EXECUTORS)
@pytest.mark.parametrize("value, message", [(math.nan, "non-finite value: y = nan"), (math.inf, "y = inf"),
                                            (1e308, None)])
def test_a_check_fails_on_a_non_finite_output_only(build_test_fmu, how, value, message):
    ex = _execution(build_test_fmu)
    try:
        (check,) = _ops(ex, Check, "b")
        check.reads[0].buffer[0] = value
        if message is None:
            assert not _run(ex, [check], how).terminations
        else:
            with pytest.raises(ComponentError, match=message) as info:
                _run(ex, [check], how)
            assert info.value.component == "b"
    finally:
        ex.finish(ok=False)


class EndsOnDiscard(RenamedComponent):
    """A user's wrapper: its FMU's Discard ends the run (a request, not a failure)."""

    def status_error(self, function: str, status: int):
        if status == 2:
            return SimulationTerminated(f"{self.name} discarded {function}", component=self.name)
        return super().status_error(function, status)


@pytest.mark.parametrize("how", EXECUTORS)
def test_a_call_status_is_judged_by_the_status_handling_of_its_op(build_test_fmu, how):
    """The crasher FMU returns Discard from its step: the wrapper's status_error makes it a request to end the run
    (the next op still runs: a's move from b), on every executor; unwrapped, the same status is a ComponentError."""
    ex = _execution(build_test_fmu, crasher_mode=6, wrapper=EndsOnDiscard)
    try:
        (step,), (move,) = _ops(ex, Step, "b"), _ops(ex, Move, "a")
        move.src[move.src_index], move.dst[move.dst_index] = 0.3, 0.0
        ended = _run(ex, [step, move], how).terminations
        assert [(type(e), e.component) for e in ended] == [(SimulationTerminated, "b")]
        assert move.dst[move.dst_index] == 0.3
    finally:
        ex.finish(ok=False)
    ex = _execution(build_test_fmu, crasher_mode=6)
    try:
        with pytest.raises(ComponentError, match="fmi2DoStep") as info:
            _run(ex, _ops(ex, Step, "b"), how)
        assert info.value.component == "b"
    finally:
        ex.finish(ok=False)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_order_of_the_ops_is_the_algorithm(build_test_fmu, algorithm):
    ex = _execution(build_test_fmu, algorithm=algorithm)
    try:
        plan = ex.algorithm.step_plan
        assert ordered(plan.components, algorithm == "gauss-seidel") == plan.ops
        seen = [(type(op).__name__, plan.components[op.comp].name) for op in plan.ops]
        per = {n: [("Move", n), ("Flush", n), ("Step", n), ("Fetch", n), ("Check", n)] for n in ("a", "g", "b")}
        if algorithm == "gauss-seidel":
            assert seen == per["a"] + per["g"] + per["b"]
        else:
            assert seen == [x for phase in (slice(0, 2), slice(2, 3), slice(3, 5)) for n in ("a", "g", "b")
                            for x in per[n][phase]]
    finally:
        ex.finish(ok=False)


def test_a_wrapped_component_ends_the_run_alike_on_every_executor(build_test_fmu, tmp_path):
    """End to end: the wrapper's Discard-ends-the-run, from t = 0.5 s, writes the same CSV on all three executors."""
    out = []
    for debug, native in ((True, False), (False, False), (False, True)):
        system = System()
        system.add(FMUComponent("a", build_test_fmu("first_order_lag", "2.0"), parameters={"T": 0.05}))
        system.add(EndsOnDiscard(FMUComponent("b", build_test_fmu("crasher", "2.0"),
                                              parameters={"mode": 6, "fail_time": 0.5}), {}))
        system.connect("a.y", "b.u")
        system.connect("b.y", "a.u", gain=-0.5)
        csv = tmp_path / f"{debug}-{native}.csv"
        result = Execution(system, Experiment(start=0.0, stop=1.0, step=H, native=native), csv=csv,
                           debug=debug, keep=False).execute()
        assert result.terminated is not None and result.terminated[0] == "b"
        assert not native or any(n.startswith("native stepping: a, b in C") for n in result.notes), result.notes
        out.append(csv.read_bytes())
    assert out[0] == out[1] == out[2]
    assert out[0].count(b"\n") == 52          # header + t = 0 .. 0.5 s
