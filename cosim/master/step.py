"""The interpreted step: one base step, run from the plan as written (cosim --debug run uses it).

It reads like libcosim's fixed_step_algorithm::do_step. The compiled step (compiled_step.py) is an
optimisation of the same plan and computes the same expressions in the same order, so both write
byte-identical results. Every call into a component sits inside `try`, and what it raises goes to
StepFailures.fail, which decides between "the component ended the run" and a ComponentError.
"""
from __future__ import annotations

from collections.abc import Callable

from cosim.core.component import FastFunction
from cosim.master.failures import StepFailures, not_an_item
from cosim.master.plan import ComponentPlan, LinearMove, StepPlan

Step = Callable[[int], None]


def _python(fn):
    """The Python callable of a fast function (the interpreted path never calls C directly)."""
    return fn.call if isinstance(fn, FastFunction) else fn


def transfer(c: ComponentPlan) -> None:
    """Move the connected values into c's writer buffers and flush them into c."""
    for w in c.writes:
        buf = w.buffer
        for m in w.moves:
            v = m.src[m.src_index]
            if m.allowed is not None and v not in m.allowed:
                raise not_an_item(m.connection, m.allowed, v)
            if m.converts:
                v = v * m.gain + m.offset
            elif m.to_bool:
                v = bool(v)
            if isinstance(m, LinearMove):
                j = m.dst_index
                buf[j] = m.previous[j] if m.source_ahead else v   # interpolate from t / extrapolate
                m.derivative[j] = (v - m.previous[j]) * m.inv_h
                m.previous[j] = v
            else:
                buf[m.dst_index] = v
        _python(w.flush)()
        if w.derivative_flush is not None:
            _python(w.derivative_flush)()


def do_step(c: ComponentPlan, t: float, h: float) -> None:
    _python(c.step)(t, h)


def fetch(c: ComponentPlan, failures: StepFailures) -> None:
    """Refresh c's reader buffers, then check that its float outputs are finite."""
    for r in c.reads:
        _python(r.fetch)()
    checked = [r.buffer for r in c.reads if r.checked]
    if not checked:
        return
    try:
        x = None
        for buf in checked:
            for j in range(len(buf)):
                x = buf[j] if x is None else x + buf[j]
        bad = x - x != 0.0      # inf - inf and nan - nan are nan
    except TypeError:
        bad = True
    if bad:
        failures.nonfinite(c.index)


def take_steps(due: list[tuple[ComponentPlan, float]], t: float, gauss_seidel: bool, failures: StepFailures) -> None:
    """The components in `due` step from t, each by its own h: in a row (Gauss-Seidel: transfer, step and fetch
    one after the other) or side by side (Jacobi: all transfers, then all steps, then all fetches)."""

    if gauss_seidel:
        for c, h in due:
            _guarded(failures, transfer, c)
            _guarded(failures, do_step, c, t, h)
            _guarded(failures, fetch, c, failures)
    else:
        for c, _ in due:
            _guarded(failures, transfer, c)
        for c, h in due:
            _guarded(failures, do_step, c, t, h)
        for c, _ in due:
            _guarded(failures, fetch, c, failures)


def _guarded(failures: StepFailures, action: Callable[..., None], c: ComponentPlan, *args: object) -> None:
    try:
        action(c, *args)
    except BaseException as exc:   # StepFailures.fail re-raises what is not a component failure
        failures.fail(c.index, exc)


def interpreted_step(plan: StepPlan, failures: StepFailures) -> Step:
    """A step(k) that advances every component due at base step k from t0 + k h."""

    def step(k: int) -> None:
        due = [(c, c.h) for c in plan.components if k % c.multiplier == 0]
        take_steps(due, plan.t0 + k * plan.h, plan.gauss_seidel, failures)

    return step
