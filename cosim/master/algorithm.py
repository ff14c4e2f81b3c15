"""Fixed-step master algorithms: Gauss-Seidel and Jacobi, multi-rate, zero-order hold or linear inputs.

Before the run the algorithm prepares one reader (batched get) and one writer (batched set) per
component and compiles the whole base step into a single Python function, so the per-step loop does
no name look-ups, no dict access and no container allocation: it moves values between preallocated
typed buffers (one reader and one writer per component and variable type) and calls the steppers.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Callable

from cosim.core.codegen import compile_function
from cosim.core.component import Component
from cosim.core.errors import ComponentError, ConfigError, CosimError, SimulationTerminated
from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.core.variables import TYPES


class FixedStepAlgorithm:
    """Compiles a system into readers, writers and one step function for a fixed base step."""

    def __init__(self, system: System, experiment: Experiment, observed: Sequence[tuple[str, str]] = ()) -> None:
        self.system = system
        self.experiment = experiment
        self.order, self.cycles = system.stepping_order()
        self.observed = list(observed)
        self.notes: list[str] = []
        self.step: Callable[[int], None] | None = None
        self.slots: dict[tuple[str, str], tuple[Any, int]] = {}
        self.terminations: list[SimulationTerminated] = []   # components that asked to end the run
        self._slot_names: dict[tuple[str, str], str] = {}

    # preparation -------------------------------------------------------------------------------------
    def _linear_inputs(self, name: str) -> bool:
        member = self.system.members[name]
        wanted = member.input_approximation or self.experiment.input_approximation
        if wanted != "linear":
            return False
        comp = member.component
        if not comp.can_interpolate_inputs:
            if member.input_approximation == "linear":
                raise ConfigError(f"component {name!r}: input_approximation = 'linear' needs an FMU that can "
                                  "interpolate inputs (canInterpolateInputs with fmi2SetRealInputDerivatives); "
                                  f"{name!r} cannot: use 'zoh' for it")
            self.notes.append(f"{name}: cannot interpolate inputs, held constant over each step (zero-order hold)")
            return False
        return True

    def prepare(self) -> None:
        """Build buffers and the compiled step; call after every component has been instantiated."""
        sysm = self.system
        exp = self.experiment
        index = {n: i for i, n in enumerate(self.order)}
        # per component, per type: the variables read (connection sources and recorded signals);
        # one reader per type, so each moves its values through a typed buffer in one call
        reads: dict[str, dict[str, list[str]]] = {n: {} for n in self.order}

        def need(comp: str, var: str) -> None:
            v = sysm.component(comp).variable(var)
            if v.kind == "clock":
                return
            names = reads[comp].setdefault(v.type, [])
            if var not in names:
                names.append(var)

        for c in sysm.connections:
            need(c.src, c.src_var)
        for comp, var in self.observed:
            need(comp, var)

        env: dict[str, Any] = {"t0": float(exp.start), "h": float(exp.step), "nonfinite": self._nonfinite,
                               "fail": self._fail, "bad_status": self._bad_status, "tobool": bool}

        def call(fn: Any, key: str, i: int, default: str) -> list[str]:
            """A call of `fn` as generated code: straight into the library when the component allows it."""
            inline = getattr(fn, "inline", None)
            if inline is None:
                env[key] = fn
                return [default]
            func, args, fname = inline
            names = []
            for j, a in enumerate(args):
                if isinstance(a, str):   # "t" or "H": the step's time and this component's step size
                    names.append(a if a == "t" else f"H{i}")
                else:
                    env[f"{key}_{j}"] = a
                    names.append(f"{key}_{j}")
            env[key] = func
            return [f"s = {key}({', '.join(names)})", "if s > 1:", f"    bad_status({i}, {fname!r}, s)"]
        self._readers: dict[str, list[tuple[Any, Any, list[str], bool]]] = {}
        fetches: dict[str, list[str]] = {}
        checks: dict[str, list[str]] = {}
        untyped: set[str] = set()     # components whose float outputs sit in Python lists (may hold anything)
        steps: dict[str, list[str]] = {}
        for n in self.order:
            comp = sysm.component(n)
            i = index[n]
            self._check_fixed_step(n, comp, exp.step * sysm.members[n].step_multiplier, exp.strict_fixed_step)
            self._readers[n] = []
            fetches[n], checks[n] = [], []
            for g, (type_, names) in enumerate(reads[n].items()):
                buf, fetch = comp.reader(names)
                is_float = TYPES[type_].kind == "float"
                self._readers[n].append((buf, fetch, names, is_float))
                key = f"r{i}" if g == 0 else f"r{i}g{g}"
                env[key] = buf
                fe = f"fe{i}" if g == 0 else f"fe{i}g{g}"
                fetches[n] += call(fetch, fe, i, f"{fe}()")
                if is_float:
                    checks[n] += [f"{key}[{j}]" for j in range(len(names))]
                    if isinstance(buf, list):
                        untyped.add(n)
                for j, v in enumerate(names):
                    self.slots[(n, v)] = (buf, j)
                    self._slot_names[(n, v)] = f"{key}[{j}]"
            steps[n] = call(comp.stepper(), f"st{i}", i, f"st{i}(t, H{i})")
            env[f"H{i}"] = float(exp.step * sysm.members[n].step_multiplier)

        blocks_in: dict[str, list[str]] = {}
        self._history: list[tuple[list[float], int, tuple[Any, int], float, float]] = []
        self._writers: dict[str, list[tuple[Any, Any]]] = {}
        for n in self.order:
            i = index[n]
            member = sysm.members[n]
            by_type: dict[str, list[Any]] = {}
            for c in sysm.inputs_of(n):
                by_type.setdefault(member.component.variable(c.dst_var).type, []).append(c)
            lines: list[str] = []
            self._writers[n] = []
            for g, (type_, conns) in enumerate(by_type.items()):
                w = f"w{i}" if g == 0 else f"w{i}g{g}"
                buf, flush = member.component.writer([c.dst_var for c in conns])
                self._writers[n].append((buf, flush))
                env[w] = buf
                linear = type_ == "Float64" and self._linear_inputs(n)
                if linear:
                    dbuf, dflush = member.component.derivative_writer([c.dst_var for c in conns])
                    env[f"d{i}"], env[f"dfl{i}"] = dbuf, dflush
                    env[f"p{i}"] = [0.0] * len(conns)
                    env[f"iH{i}"] = 1.0 / (exp.step * member.step_multiplier)
                for j, c in enumerate(conns):
                    src = self.slots[(c.src, c.src_var)]
                    s = self._slot_names[(c.src, c.src_var)]
                    if c.has_conversion:
                        s = f"{s} * {c.gain!r} + {c.offset!r}"
                    elif TYPES[type_].kind == "boolean" and isinstance(buf, list):
                        s = f"tobool({s})"     # an FMI 2.0 Boolean is a C int: a Python component gets a bool
                    if not linear:
                        lines.append(f"{w}[{j}] = {s}")
                        continue
                    self._history.append((env[f"p{i}"], j, src, c.gain, c.offset))
                    if exp.algorithm == "gauss-seidel" and index[c.src] < i:
                        # the source has already stepped to t + H: interpolate from its value at t
                        lines.append(f"v = {s}; {w}[{j}] = p{i}[{j}]; d{i}[{j}] = (v - p{i}[{j}]) * iH{i}; "
                                     f"p{i}[{j}] = v")
                    else:
                        # the source is still at t: extrapolate with the slope of its last interval
                        lines.append(f"v = {s}; {w}[{j}] = v; d{i}[{j}] = (v - p{i}[{j}]) * iH{i}; p{i}[{j}] = v")
                fl = f"fl{i}" if g == 0 else f"fl{i}g{g}"
                lines += call(flush, fl, i, f"{fl}()")
                if linear:
                    lines.append(f"dfl{i}()")
            blocks_in[n] = lines

        def step_lines(n: str) -> list[str]:
            return ["try:"] + ["    " + ln for ln in steps[n]] + ["except BaseException as e:", f"    fail({index[n]}, e)"]

        def fetch_lines(n: str) -> list[str]:
            i = index[n]
            if not checks[n]:
                return fetches[n]
            check = [f"x = {' + '.join(checks[n])}", "if x - x != 0.0:", f"    nonfinite({i})"]
            if n in untyped:    # a str in a float output: named by nonfinite, not a bare TypeError
                check = ["try:", *("    " + ln for ln in check), "except TypeError:", f"    nonfinite({i})"]
            return fetches[n] + check

        def guarded(n: str, lines: list[str]) -> list[str]:
            mult = sysm.members[n].step_multiplier
            if mult == 1 or not lines:
                return lines
            return [f"if k % {mult} == 0:"] + ["    " + ln for ln in lines]

        body = ["t = t0 + k * h"]
        if exp.algorithm == "gauss-seidel":
            for n in self.order:
                body += guarded(n, blocks_in[n] + step_lines(n) + fetch_lines(n))
        else:
            for n in self.order:
                body += guarded(n, blocks_in[n])
            for n in self.order:
                body += guarded(n, step_lines(n))
            for n in self.order:
                body += guarded(n, fetch_lines(n))
        self.step = compile_function("step", ["k"], body, env, "<cosim-master-step>")

    def _fail(self, i: int, exc: BaseException) -> None:
        """A component's step raised: a request to end the run is noted (the step goes on for the others, so
        the last row is complete); anything else becomes a ComponentError naming the component."""
        name = self.order[i]
        if isinstance(exc, SimulationTerminated):
            exc.component = exc.component or name
            self.terminations.append(exc)
            return
        if isinstance(exc, CosimError):
            if isinstance(exc, ComponentError) and exc.component is None:
                exc.component = name
            raise exc
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise exc
        raise ComponentError(f"component {name!r} raised {type(exc).__name__}: {exc}", component=name) from exc

    def _check_fixed_step(self, name: str, comp: Component, h: float, strict: bool) -> None:
        """FMI 3.0 fixedInternalStepSize is information for the importer, not a constraint: the FMU takes any
        communication step and its outputs change only when a whole internal step fits. A note says so;
        `strict_fixed_step` makes it an error."""
        fixed = comp.fixed_internal_step
        if not fixed:
            return
        n = h / fixed
        if abs(n - round(n)) <= 1e-9 * max(1.0, n) and round(n) >= 1:
            return
        if strict:
            raise ConfigError(f"component {name!r} has a fixed internal step of {fixed!r} s "
                              f"(fixedInternalStepSize); its communication step {h!r} s must be a whole "
                              f"multiple of it (strict_fixed_step = true): choose the base step or its "
                              "step_multiplier accordingly")
        self.notes.append(f"outputs of {name} change only every {fixed * 1e3:g} ms (its fixedInternalStepSize), "
                          f"its communication step is {h * 1e3:g} ms")

    def _bad_status(self, i: int, function: str, status: int) -> None:
        self._fail(i, self.system.component(self.order[i]).status_error(function, status))

    def _nonfinite(self, i: int) -> None:
        name = self.order[i]
        values = [(v, buf[j]) for buf, _, names, is_float in self._readers[name] if is_float
                  for j, v in enumerate(names)]
        wrong = [f"{v} = {x!r}" for v, x in values if not isinstance(x, (int, float)) or isinstance(x, bool)]
        if wrong:
            raise ComponentError(f"component {name!r} produced a value that is not a number for a Float64/Float32 "
                                 f"output: {', '.join(wrong)}", component=name)
        bad = [f"{v} = {x!r}" for v, x in values if not math.isfinite(x)]
        raise ComponentError(f"component {name!r} produced a non-finite value: {', '.join(bad)}", component=name)

    # initialisation ----------------------------------------------------------------------------------
    def propagate(self, max_iterations: int = 100, rtol: float = 1e-10) -> None:
        """Push connected values downstream in stepping order; iterate until a fixed point on cycles.

        With max_iterations = 1 it is a single pass (after initialisation, to hand on the initial outputs).
        """
        conns = sorted(self.system.connections, key=lambda c: self.order.index(c.dst))
        if not conns:
            return
        previous: list[Any] | None = None
        for _ in range(max_iterations):
            values = [self._transfer(c) for c in conns]
            if previous is not None and all(
                    (a == b) or (isinstance(a, float) and abs(a - b) <= rtol * max(1.0, abs(a), abs(b)))
                    for a, b in zip(values, previous)):
                return
            if not self.cycles or max_iterations == 1:
                return
            previous = values
        loops = "; ".join(" -> ".join(cyc + [cyc[0]]) for cyc in self.cycles)
        raise ConfigError(f"initialisation did not converge in {max_iterations} passes over the loop(s) {loops}: "
                          "the connections form an algebraic loop without a solution the master can reach; "
                          "break the loop or give one of its inputs a start value nearer the solution")

    def feed(self, name: str) -> None:
        """Set the connected inputs of one component from the current values of their sources."""
        for c in self.system.inputs_of(name):
            self._transfer(c)

    def _transfer(self, c: Any) -> Any:
        """Slow path: copy one connection's value (with its gain and offset) and return it."""
        try:
            v = self.system.component(c.src).get([c.src_var])[0]
        except CosimError:
            raise
        except Exception as exc:   # a fault of the component, not of the engine
            raise ComponentError(f"component {c.src!r}: reading {c.src_var!r} raised {type(exc).__name__}: {exc}",
                                 component=c.src) from exc
        if c.has_conversion:
            v = v * c.gain + c.offset
        try:
            self.system.component(c.dst).set({c.dst_var: v})
        except CosimError:
            raise
        except Exception as exc:
            raise ComponentError(f"component {c.dst!r}: setting {c.dst_var!r} = {v!r} raised {type(exc).__name__}: "
                                 f"{exc}", component=c.dst) from exc
        return v

    def refresh(self) -> None:
        """Read every buffer once (after initialisation), check the values, start the input histories."""
        for i, n in enumerate(self.order):
            for buf, fetch, _, is_float in self._readers[n]:
                fetch()
                try:
                    if is_float and any(not math.isfinite(buf[j]) for j in range(len(buf))):
                        self._nonfinite(i)
                except TypeError:
                    self._nonfinite(i)
        for hist, j, (buf, idx), gain, offset in self._history:
            hist[j] = buf[idx] * gain + offset
