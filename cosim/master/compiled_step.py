"""The compiled step: the step plan as one generated Python function (the default; --debug runs step.py).

The generated code does what the interpreted step does, in the same order and with the same
expressions, without name look-ups, dict access or allocation per step: `w0[1] = r2[0] * 2.0 + 0.5`,
fast calls straight into the FMU library (`s = fl0(inst, vr, n, buf); if s > 1: bad_status(0, ...)`),
`if k % 4 == 0:` for a component with step multiplier 4. Its source is in `linecache` (see core.codegen).
"""
from __future__ import annotations

import linecache
import re
from typing import Any

from cosim.core.codegen import compile_function
from cosim.core.component import FastFunction, H, T
from cosim.master.failures import StepFailures, not_an_item
from cosim.master.plan import ComponentPlan, LinearMove, StepPlan
from cosim.master.step import Step


class _Code:
    """The environment (names bound as fast locals) and the per-component lines of one step function."""

    def __init__(self, plan: StepPlan, failures: StepFailures) -> None:
        self.plan = plan
        self.env: dict[str, Any] = {"t0": float(plan.t0), "h": float(plan.h), "fail": failures.fail,
                                    "bad_status": failures.bad_status, "nonfinite": failures.nonfinite,
                                    "tobool": bool}
        self.buffer_names: dict[int, str] = {}
        for c in plan.components:
            self.env[f"H{c.index}"] = float(c.h)
            for g, r in enumerate(c.reads):
                key = f"r{c.index}" if g == 0 else f"r{c.index}g{g}"
                self.env[key] = r.buffer
                self.buffer_names[id(r.buffer)] = key

    def call(self, fn: Any, key: str, i: int, args: str) -> list[str]:
        """A call of `fn`: inlined into the library when it is a FastFunction, else a plain call."""
        if not isinstance(fn, FastFunction):
            self.env[key] = fn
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
        self.env[key] = fast.func
        if fast.keep:
            self.env[f"{key}_keep"] = fast.keep   # what the integer arguments point to, alive with the step
        lines = [f"s = {key}({', '.join(names)})", "if s > 1:", f"    bad_status({i}, {fast.name!r}, s)"]
        if fast.flags:
            for q, flag in enumerate(fast.flags):
                self.env[f"{key}_f{q}"] = flag
            self.env[f"{key}_on"] = fast.on_flag
            lines += [f"if {' or '.join(f'{key}_f{q}.value' for q in range(len(fast.flags)))}:",
                      f"    {key}_on(t, H{i})"]
        return lines

    def move_lines(self, c: ComponentPlan) -> list[str]:
        i, lines = c.index, []
        for g, w in enumerate(c.writes):
            key = f"w{i}" if g == 0 else f"w{i}g{g}"
            self.env[key] = w.buffer
            for m in w.moves:
                s = f"{self.buffer_names[id(m.src)]}[{m.src_index}]"
                if m.converts:
                    s = f"{s} * {m.gain!r} + {m.offset!r}"
                elif m.to_bool:
                    s = f"tobool({s})"
                j = m.dst_index
                if m.allowed is not None:     # into an Enumeration: the value must be one of its items
                    self.env[f"{key}c{j}"], self.env[f"{key}a{j}"], self.env["notitem"] = m.connection, m.allowed, \
                        not_an_item
                    lines += [f"v = {s}", f"if v not in {key}a{j}:", f"    raise notitem({key}c{j}, {key}a{j}, v)"]
                    s = "v"
                if not isinstance(m, LinearMove):
                    lines.append(f"{key}[{j}] = {s}")
                    continue
                p, d = f"p{i}g{g}", f"d{i}g{g}"
                self.env[p], self.env[d], self.env[f"iH{i}"] = m.previous, m.derivative, m.inv_h
                first = f"{p}[{j}]" if m.source_ahead else "v"
                lines.append(f"v = {s}; {key}[{j}] = {first}; {d}[{j}] = (v - {p}[{j}]) * iH{i}; {p}[{j}] = v")
            fl = f"fl{i}" if g == 0 else f"fl{i}g{g}"
            lines += self.call(w.flush, fl, i, "")
            if w.derivative_flush is not None:
                lines += self.call(w.derivative_flush, f"dfl{i}g{g}", i, "")
        return lines

    def step_lines(self, c: ComponentPlan) -> list[str]:
        return self.call(c.step, f"st{c.index}", c.index, f"t, H{c.index}")

    def fetch_lines(self, c: ComponentPlan) -> list[str]:
        i, lines, checks = c.index, [], []
        for g, r in enumerate(c.reads):
            key = f"r{i}" if g == 0 else f"r{i}g{g}"
            lines += self.call(r.fetch, f"fe{i}" if g == 0 else f"fe{i}g{g}", i, "")
            if r.checked:
                checks += [f"{key}[{j}]" for j in range(len(r.names))]
        if not checks:
            return lines
        check = [f"x = {' + '.join(checks)}", "if x - x != 0.0:", f"    nonfinite({i})"]
        if c.untyped:    # a str in a float output: named by nonfinite, not a bare TypeError
            check = ["try:", *("    " + ln for ln in check), "except TypeError:", f"    nonfinite({i})"]
        return lines + check


def _try(c: ComponentPlan, lines: list[str]) -> list[str]:
    """Calls into the component inside try: StepFailures.fail decides what a failure means."""
    if not lines:
        return []
    return ["try:", *("    " + ln for ln in lines), "except BaseException as e:", f"    fail({c.index}, e)"]


def _due(c: ComponentPlan, lines: list[str]) -> list[str]:
    """Run every `multiplier` base steps."""
    if c.multiplier == 1 or not lines:
        return lines
    return [f"if k % {c.multiplier} == 0:", *("    " + ln for ln in lines)]


def compile_step(plan: StepPlan, failures: StepFailures) -> Step:
    """The plan as one generated function step(k), equivalent to interpreted_step(plan, failures)."""
    code = _Code(plan, failures)
    body = ["t = t0 + k * h"]
    if plan.gauss_seidel:
        for c in plan.components:
            body += _due(c, _try(c, code.move_lines(c)) + _try(c, code.step_lines(c)) + _try(c, code.fetch_lines(c)))
    else:
        moves = [_due(c, _try(c, code.move_lines(c))) for c in plan.components]
        steps = [_due(c, _try(c, code.step_lines(c))) for c in plan.components]
        fetches = [_due(c, _try(c, code.fetch_lines(c))) for c in plan.components]
        for block in (*moves, *steps, *fetches):
            body += block
    return compile_function("step", ["k"], body, code.env, "<cosim-step>")


_CALLS = {"st": "its step", "fl": "setting its inputs", "fe": "getting its outputs"}


def call_in_progress(plan: StepPlan, frame: Any) -> str | None:
    """The component call the step is in, for a call that does not return: read from the line a generated step is
    at (`st3(...)`: component 3's step), or from the interpreted step's frame (its ComponentPlan `c`); None when
    `frame` and its callers are neither."""
    while frame is not None:
        c, t = frame.f_locals.get("c"), frame.f_locals.get("t")
        if isinstance(c, ComponentPlan) and isinstance(t, float):
            return f"component {c.name!r} did not return from {frame.f_code.co_name} at t = {t:.6g} s"
        if frame.f_code.co_filename.startswith("<cosim-step"):
            found = re.search(r"\b(st|fl|fe)(\d+)\(", linecache.getline(frame.f_code.co_filename, frame.f_lineno))
            if not found:
                return None
            k = frame.f_locals.get("k", 0)
            return (f"component {plan.components[int(found.group(2))].name!r} did not return from "
                    f"{_CALLS[found.group(1)]} at t = {plan.t0 + k * plan.h:.6g} s (step {k})")
        frame = frame.f_back
    return None
