"""The compiled step: the plan's ops as one generated Python function (the default; --debug runs step.py).

The generated code does what the interpreted step does, op by op in the same order and with the same
expressions, without name look-ups, dict access or allocation per step: a move `b3[1] = b0[0] * 2.0 + 0.5`,
a fast call straight into the FMU library (`s = fl0_1(inst, vr, n, buf); if s > 1: fail(0, fl0_1e(...))`),
`if k % 4 == 0:` around the ops of a component with step multiplier 4. Its source is in `linecache` (see
core.codegen).
"""
from __future__ import annotations

import itertools
import linecache
import re
from typing import Any

from cosim.core.codegen import compile_function
from cosim.core.component import FastFunction, H, T
from cosim.master.failures import StepFailures, not_an_item
from cosim.master.plan import Call, Check, Fetch, Flush, LinearMove, Move, Op, Step, StepPlan
from cosim.master.step import StepFunction

_KEYS = {Flush: "fl", Step: "st", Fetch: "fe"}


class StepCode:
    """The environment (names bound as fast locals) and the lines of each op of one step function."""

    def __init__(self, plan: StepPlan, failures: StepFailures) -> None:
        self.env: dict[str, Any] = {"t0": float(plan.t0), "h": float(plan.h), "fail": failures.fail,
                                    "nonfinite": failures.nonfinite, "tobool": bool, "notitem": not_an_item}
        for c in plan.components:
            self.env[f"H{c.index}"] = float(c.h)
        self._names: dict[int, str] = {}     # id of a buffer (or a list of values) -> its name
        self._count = itertools.count()

    def name(self, value: Any) -> str:
        """The name a buffer or a list of values has in the generated code (one name per object)."""
        key = self._names.get(id(value))
        if key is None:
            key = self._names[id(value)] = f"b{len(self._names)}"
            self.env[key] = value
        return key

    def lines(self, op: Op) -> list[str]:
        """What `op` does, as lines (StepFailures.fail, in `try` around them, decides what a failure means)."""
        if isinstance(op, Move):
            return self._move(op)
        if isinstance(op, Check):
            return self._check(op)
        return self._call(op, "t, H{}".format(op.comp) if isinstance(op, Step) else "")

    def _move(self, m: Move) -> list[str]:
        s = f"{self.name(m.src)}[{m.src_index}]"
        if m.converts:
            s = f"{s} * {m.gain!r} + {m.offset!r}"
        elif m.to_bool:
            s = f"tobool({s})"
        dst, j, lines = self.name(m.dst), m.dst_index, []
        if m.allowed is not None:     # into an Enumeration: the value must be one of its items
            items, conn = self.name(m.allowed), self.name(m.connection)
            lines += [f"v = {s}", f"if v not in {items}:", f"    raise notitem({conn}, {items}, v)"]
            s = "v"
        if not isinstance(m, LinearMove):
            return lines + [f"{dst}[{j}] = {s}"]
        p, d = self.name(m.previous), self.name(m.derivative)
        self.env[f"iH{m.comp}"] = m.inv_h
        first = f"{p}[{j}]" if m.source_ahead else "v"
        return lines + [f"v = {s}; {dst}[{j}] = {first}; {d}[{j}] = (v - {p}[{j}]) * iH{m.comp}; {p}[{j}] = v"]

    def _call(self, op: Call, args: str) -> list[str]:
        """The op's call: inlined into the library when it is a FastFunction, else a plain call."""
        i, fn = op.comp, op.fn
        key = f"{_KEYS[type(op)]}{i}_{next(self._count)}"
        self.env[key] = fn
        if not isinstance(fn, FastFunction):
            return [f"{key}({args})"]
        fast = fn.fast
        names = []
        for j, a in enumerate(fast.args):
            if a is T:
                names.append("t")
            elif a is H:
                names.append(f"H{i}")
            else:
                self.env[f"{key}_{j}"] = a
                names.append(f"{key}_{j}")
        self.env[key], self.env[f"{key}e"] = fast.func, op.status_error
        if fast.keep:
            self.env[f"{key}_keep"] = fast.keep   # what the integer arguments point to, alive with the step
        lines = [f"s = {key}({', '.join(names)})", "if s > 1:", f"    fail({i}, {key}e({fast.name!r}, s))"]
        if fast.flags:
            for q, flag in enumerate(fast.flags):
                self.env[f"{key}_f{q}"] = flag
            self.env[f"{key}_on"] = fast.on_flag
            lines += [f"if {' or '.join(f'{key}_f{q}.value' for q in range(len(fast.flags)))}:",
                      f"    {key}_on(t, H{i})"]
        return lines

    def _check(self, op: Check) -> list[str]:
        terms = [f"{self.name(r.buffer)}[{j}]" for r in op.reads for j in range(len(r.names))]
        check = [f"x = {' + '.join(terms)}", "if x - x != 0.0:", f"    nonfinite({op.comp})"]
        if op.untyped:    # a str in a float output: named by nonfinite, not a bare TypeError
            check = ["try:", *("    " + ln for ln in check), "except TypeError:", f"    nonfinite({op.comp})"]
        return check


def guarded(op: Op, lines: list[str]) -> list[str]:
    """An op's lines inside try: StepFailures.fail decides what a failure means."""
    return ["try:", *("    " + ln for ln in lines), "except BaseException as e:", f"    fail({op.comp}, e)"]


def due(multiplier: int, lines: list[str]) -> list[str]:
    """Run every `multiplier` base steps."""
    if multiplier == 1 or not lines:
        return lines
    return [f"if k % {multiplier} == 0:", *("    " + ln for ln in lines)]


def compile_step(plan: StepPlan, failures: StepFailures) -> StepFunction:
    """The plan as one generated function step(k), equivalent to interpreted_step(plan, failures)."""
    code = StepCode(plan, failures)
    body = ["t = t0 + k * h"]
    for multiplier, ops in itertools.groupby(plan.ops, key=lambda op: op.multiplier):
        body += due(multiplier, [ln for op in ops for ln in guarded(op, code.lines(op))])
    return compile_function("step", ["k"], body, code.env, "<cosim-step>")


_WHAT = {Step: "its step", Flush: "setting its inputs", Fetch: "getting its outputs"}
_CALLS = {_KEYS[kind]: what for kind, what in _WHAT.items()}


def call_in_progress(plan: StepPlan, frame: Any) -> str | None:
    """The component call the step is in, for a call that does not return: read from the line a generated step is
    at (`st3_7(...)`: component 3's step), or from the interpreted step's frame (its op and time); None when
    `frame` and its callers are neither."""
    while frame is not None:
        op, t = frame.f_locals.get("op"), frame.f_locals.get("t")
        if isinstance(op, Op) and isinstance(t, float):
            what = _WHAT.get(type(op), "its inputs")
            return f"component {plan.components[op.comp].name!r} did not return from {what} at t = {t:.6g} s"
        if frame.f_code.co_filename.startswith("<cosim-step"):
            found = re.search(r"\b(st|fl|fe)(\d+)_\d+\(", linecache.getline(frame.f_code.co_filename, frame.f_lineno))
            if not found:
                return None
            k = frame.f_locals.get("k", 0)
            return (f"component {plan.components[int(found.group(2))].name!r} did not return from "
                    f"{_CALLS[found.group(1)]} at t = {plan.t0 + k * plan.h:.6g} s (step {k})")
        frame = frame.f_back
    return None
