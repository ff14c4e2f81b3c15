"""The interpreted step: one base step, run from the plan's ops as written (cosim --debug run uses it).

It reads like libcosim's fixed_step_algorithm::do_step: one loop over the ops, each op run by its function in
RUN. The compiled step (compiled_step.py) and the native kernel (native/) run the same ops with the same
expressions in the same order, so all write byte-identical results. Every op runs inside `try`, and what it
raises goes to StepFailures.fail, which decides between "the component ended the run" (the next op runs) and a
ComponentError.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from cosim.core.component import FastFunction, H, T
from cosim.master.failures import StepFailures, not_an_item
from cosim.master.plan import Check, Fetch, Flush, LinearMove, Move, Op, Step, StepPlan

StepFunction = Callable[[int], None]


def _call(op: Fetch | Flush | Step, failures: StepFailures, *args: float) -> None:
    """The op's call: through its fast call when it has one (its FMI status judged as the compiled step does)."""
    fn = op.fn
    if not isinstance(fn, FastFunction):
        fn(*args)
        return
    fast = fn.fast
    values = [args[0] if a is T else args[1] if a is H else a for a in fast.args] if args else fast.args
    s = fast.func(*values)
    if s > 1:
        failures.fail(op.comp, op.status_error(fast.name, s))
    if fast.flags and any(f.value for f in fast.flags):
        fast.on_flag(*args)


def move(op: Move, t: float, h: float, failures: StepFailures) -> None:
    v = op.src[op.src_index]
    if op.allowed is not None and v not in op.allowed:
        raise not_an_item(op.connection, op.allowed, v)
    if op.converts:
        v = v * op.gain + op.offset
    elif op.to_bool:
        v = bool(v)
    op.dst[op.dst_index] = v


def linear_move(op: LinearMove, t: float, h: float, failures: StepFailures) -> None:
    v = op.src[op.src_index]
    if op.converts:
        v = v * op.gain + op.offset
    j = op.dst_index
    op.dst[j] = op.previous[j] if op.source_ahead else v   # interpolate from t / extrapolate
    op.derivative[j] = (v - op.previous[j]) * op.inv_h
    op.previous[j] = v


def flush(op: Flush, t: float, h: float, failures: StepFailures) -> None:
    _call(op, failures)


def do_step(op: Step, t: float, h: float, failures: StepFailures) -> None:
    _call(op, failures, t, h)


def fetch(op: Fetch, t: float, h: float, failures: StepFailures) -> None:
    _call(op, failures)


def check(op: Check, t: float, h: float, failures: StepFailures) -> None:
    """The sum of the checked outputs is finite, or the failure names the ones that are not."""
    try:
        x = None
        for r in op.reads:
            buf = r.buffer
            for j in range(len(buf)):
                x = buf[j] if x is None else x + buf[j]
        bad = x - x != 0.0      # inf - inf and nan - nan are nan
    except TypeError:
        bad = True
    if bad:
        failures.nonfinite(op.comp)


RUN: dict[type, Callable[[Op, float, float, StepFailures], None]] = {
    Move: move, LinearMove: linear_move, Flush: flush, Step: do_step, Fetch: fetch, Check: check}


def run_ops(ops: Sequence[Op], t: float, steps: Sequence[float | None], failures: StepFailures) -> None:
    """The ops at time t, those of component i with its step steps[i] (None: i is not due, its ops are left out)."""
    for op in ops:
        h = steps[op.comp]
        if h is None:
            continue
        try:
            RUN[type(op)](op, t, h, failures)
        except BaseException as exc:   # StepFailures.fail re-raises what is not a component failure
            failures.fail(op.comp, exc)


def interpreted_step(plan: StepPlan, failures: StepFailures) -> StepFunction:
    """A step(k) that runs the ops of every component due at base step k from t0 + k h."""
    components = plan.components
    steps: list[float | None] = [None] * (max((c.index for c in components), default=-1) + 1)

    def step(k: int) -> None:
        for c in components:
            steps[c.index] = c.h if k % c.multiplier == 0 else None
        run_ops(plan.ops, plan.t0 + k * plan.h, steps, failures)

    return step
