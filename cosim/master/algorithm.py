"""Fixed-step master algorithms: Gauss-Seidel and Jacobi, multi-rate, zero-order hold or linear inputs.

Before the run the algorithm prepares one reader (batched get) and one writer (batched set) per
component and variable type, and puts them with the steppers and the connection moves into a StepPlan
(plan.py): an ordered list of ops, in the order of the algorithm (`ordered`, the one place where Gauss-Seidel
and Jacobi differ). The step runs that list: interpreted (step.py, for --debug), compiled into one Python
function (compiled_step.py), which does no name look-ups, no dict access and no allocation per step, or in the
native kernel (native/). The algorithm also initialises the system: propagate, feed, exit initialisation and
refresh (Algorithm.initialize and start).

FixedStepAlgorithm implements the interface an Execution is handed (Algorithm, algorithm_base.py);
IteratedAlgorithm (coupling.py) and VariableStepAlgorithm (step_control.py) build on it.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Callable

from cosim.core.component import Component
from cosim.core.errors import ComponentError, ConfigError, CosimError, SimulationTerminated
from cosim.core.experiment import Experiment
from cosim.core.system import System, checked_items
from cosim.core.variables import TYPES
from cosim.master.algorithm_base import Algorithm
from cosim.master.compiled_step import compile_step
from cosim.master.event_rows import records_events
from cosim.master.events import EventStep, clocks_note
from cosim.master.failures import StepFailures, lifecycle, not_an_item
from cosim.master.plan import ComponentPlan, Fetch, LinearMove, Move, Op, Read, StepPlan, Write
from cosim.master.step import interpreted_step

SAMPLE_PERIODS = ("sample_period", "sample_time")   # parameters (s) by which a component declares its sample period


def ordered(components: Sequence[ComponentPlan], gauss_seidel: bool) -> list[Op]:
    """One base step's ops. Gauss-Seidel: component after component, each its inputs, its step, its outputs (a
    component reads what the ones before it computed in this step); Jacobi: every component's inputs, then every
    step, then every output (all read the values at t). A linear input whose source's fetch runs before it
    interpolates from the source's value at t (source_ahead)."""
    phases = [c.ops() for c in components]
    if gauss_seidel:
        ops = [op for p in phases for phase in p for op in phase]
    else:
        ops = [op for phase in range(3) for p in phases for op in p[phase]]
    fetched: set[int] = set()
    for op in ops:
        if isinstance(op, Fetch):
            fetched.add(id(op.read.buffer))
        elif isinstance(op, LinearMove):
            op.source_ahead = id(op.src) in fetched
    return ops


class FixedStepAlgorithm(Algorithm):
    """Builds the step plan of a system for a fixed base step: readers, writers, steppers, moves."""

    def __init__(self, system: System, experiment: Experiment, observed: Sequence[tuple[str, str]] = ()) -> None:
        self.system = system
        self.experiment = experiment
        self.order, self.cycles = system.stepping_order()
        self.observed = list(observed)
        self.notes: list[str] = []
        self.step: Callable[[int], None] = _not_prepared
        self.slots: dict[tuple[str, str], tuple[Any, int]] = {}
        self.terminations: list[SimulationTerminated] = []   # components that asked to end the run
        self._readers: dict[str, list[Read]] = {}
        self.step_plan: StepPlan | None = None
        self.failures: StepFailures | None = None
        self.events: EventStep | None = None        # the step in pieces between events (FMI 3.0 event mode)
        self.event_rows: Any = None                 # [output] events: the recorder that adds the rows at events
                                                    # (Execution sets it from its options)
        self._configure_event_mode()

    # preparation -------------------------------------------------------------------------------------
    def _configure_event_mode(self) -> None:
        """Before instantiation: input clocks refused (none is ticked), and which FMUs run in FMI 3.0 event mode (a
        component's event_mode, else [experiment] event_mode for every FMU that has one), and whether they may
        return early: only where every other component can be rolled back to the start of the step
        (canGetAndSetFMUState)."""
        wanted = []
        for member in self.system.members.values():
            comp = member.component
            if member.event_mode or (member.event_mode is None and self.experiment.event_mode and
                                     comp.has_event_mode):
                wanted.append(comp)
        self._refuse_unticked_clocks(wanted)
        if not wanted:
            if self.experiment.event_mode:
                raise ConfigError("[experiment] event_mode = true, but no component is an FMI 3.0 co-simulation FMU "
                                  "with hasEventMode = true")
            return
        if self.experiment.step_control is not None or (self.experiment.coupling is not None and
                                                        self.experiment.coupling.iterate):
            raise ConfigError("event_mode = true is not supported together with [experiment.step_control] or "
                              "[experiment.coupling] iterate (the step in pieces between events runs on its own)")
        rollback = [m.component.name for m in self.system.members.values() if not m.component.can_get_set_state]
        for comp in wanted:   # early return where the FMU can (mightReturnEarlyFromDoStep, or on request at an
            # intermediate update: canReturnEarlyAfterIntermediateUpdate) and the others roll back
            comp.use_event_mode(early_return=not rollback and (comp.capabilities.might_return_early or
                                                               comp.returns_early_on_request))
        if rollback:
            self.notes.append(f"event mode without early return: {', '.join(rollback)} cannot be rolled back "
                              "(canGetAndSetFMUState = false), so events inside a step are handled by the FMU itself")

    def events_only(self, conn: Any) -> bool:
        """A clock connection, or one into a clocked variable of an FMU in event mode: handed on at events only
        (cosim.master.events)."""
        dst = self.system.component(conn.dst)
        return bool(self.system.component(conn.src).variable(conn.src_var).kind == "clock" or
                    (dst.event_mode and dst.variable(conn.dst_var).extra.get("clocks")))

    def _refuse_unticked_clocks(self, ticked: Sequence[Component]) -> None:
        """Clocks are ticked in event mode and scheduled execution only: an FMU outside them with an input clock is
        refused (an output clock gets a note), and so is a clock connection unless both its FMUs run in event mode
        or it joins two clocks of one scheduled-execution FMU."""
        for c in self.system.connections:
            src = self.system.component(c.src)
            if src.variable(c.src_var).kind == "clock" and src.interface == "scheduled-execution":
                dst = self.system.component(c.dst)
                if dst.interface != "scheduled-execution" and dst not in ticked:
                    raise ConfigError(f"connection {c}: an output clock of a scheduled-execution FMU triggers input "
                                      "clocks of scheduled-execution FMUs and of FMUs in event mode ([experiment] "
                                      "event_mode = true) only")
                if dst.interface == "scheduled-execution" and c.dst != c.src and \
                        self.order.index(c.dst) < self.order.index(c.src):
                    raise ConfigError(f"connection {c}: {c.dst} steps before {c.src}, so its partition would run after "
                                      f"it had passed the tick; give [experiment] order with {c.src} before {c.dst}")
                src.connect_clock(c.src_var, dst, c.dst_var)
        for name, member in self.system.members.items():
            comp = member.component
            for clock, times in getattr(comp, "clock_ticks", {}).items():
                early = [t for t in times if t < self.experiment.start]
                if early:
                    raise ConfigError(f"component {name!r}: ticks.{clock} = {early[0]!r} s is before the start time "
                                      f"{self.experiment.start!r} s")
            if comp.interface == "scheduled-execution":
                comp.feed = lambda name=name: self.feed(name)
                continue
            if comp.model_description is not None and comp not in ticked:   # Python components: no clock semantics
                refusal, note = clocks_note(name, comp.variables)
                if refusal:
                    raise ConfigError(refusal)
                self.notes += [note] if note else []
        for c in self.system.connections:
            if self.system.component(c.src).interface == "scheduled-execution":
                continue
            if self.system.component(c.src).variable(c.src_var).kind != "clock":
                continue
            dst = self.system.component(c.dst)
            if not (self.system.component(c.src) in ticked and (dst in ticked or
                                                                dst.interface == "scheduled-execution")):
                raise ConfigError(f"connection {c}: a clock connection needs both FMUs in event mode "
                                  "([experiment] event_mode = true, FMI 3.0 co-simulation with hasEventMode)")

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

    def plan(self) -> StepPlan:
        """The step plan (see plan.py); call after every component has been instantiated and initialised."""
        exp = self.experiment
        components = []
        for i, n in enumerate(self.order):
            member = self.system.members[n]
            h = float(exp.step * member.step_multiplier)
            self._check_fixed_step(n, member.component, exp.step * member.step_multiplier, exp.strict_fixed_step)
            self._check_sample_period(n, member.component, h)
            components.append(ComponentPlan(index=i, name=n, component=member.component,
                                            multiplier=member.step_multiplier, h=h, writes=[],
                                            step=member.component.stepper(), reads=self._reads(n)))
        for c in components:
            c.writes = self._writes(c)
        plan = StepPlan(t0=float(exp.start), h=float(exp.step), components=components,
                        ops=ordered(components, exp.algorithm == "gauss-seidel"), slots=self.slots)
        self.step_plan = plan
        return plan

    def _reads(self, name: str) -> list[Read]:
        """One reader per type of the variables read from `name` (connection sources and recorded signals),
        so each moves its values through a typed buffer in one call."""
        by_type: dict[str, list[str]] = {}
        wanted = [(c.src, c.src_var) for c in self.system.connections] + self.observed
        comp = self.system.component(name)
        for cname, var in wanted:
            if cname != name:
                continue
            v = comp.variable(var)
            if v.kind == "clock":
                continue
            names = by_type.setdefault(v.type, [])
            if var not in names:
                names.append(var)
        reads = []
        for type_, names in by_type.items():
            buf, fetch = comp.reader(names)
            reads.append(Read(buffer=buf, fetch=fetch, names=names, checked=TYPES[type_].kind == "float"))
            for j, v in enumerate(names):
                self.slots[(name, v)] = (buf, j)
        self._readers[name] = reads
        return reads

    def _writes(self, c: ComponentPlan) -> list[Write]:
        """One writer per type of the connected inputs of component c, with the moves that fill it."""
        by_type: dict[str, list[Any]] = {}
        for conn in self.system.inputs_of(c.name):
            if self.events_only(conn):
                continue
            by_type.setdefault(c.component.variable(conn.dst_var).type, []).append(conn)
        writes = []
        for type_, conns in by_type.items():
            buf, flush = c.component.writer([conn.dst_var for conn in conns])
            linear = type_ == "Float64" and self._linear_inputs(c.name)
            write = Write(buffer=buf, flush=flush, moves=[])
            if linear:
                dbuf, dflush = c.component.derivative_writer([conn.dst_var for conn in conns])
                write.derivative_flush = dflush
                previous = [0.0] * len(conns)
            for j, conn in enumerate(conns):
                src, src_index = self.slots[(conn.src, conn.src_var)]
                allowed = checked_items(self.system.component(conn.src).variable(conn.src_var),
                                        c.component.variable(conn.dst_var))
                common = dict(comp=c.index, multiplier=c.multiplier, src=src, src_index=src_index, dst=buf,
                              dst_index=j, gain=conn.gain, offset=conn.offset,
                              converts=conn.has_conversion, allowed=allowed,
                              to_bool=TYPES[type_].kind == "boolean" and isinstance(buf, list), connection=conn)
                if linear:
                    write.moves.append(LinearMove(**common, previous=previous, derivative=dbuf, inv_h=1.0 / c.h))
                else:
                    write.moves.append(Move(**common))
            writes.append(write)
        return writes

    def prepare(self, debug: bool = False) -> None:
        """Build the plan and its step function (interpreted with debug, else compiled) as self.step."""
        plan = self.plan()
        self.failures = StepFailures(plan)
        self.terminations = self.failures.terminations
        model_exchange = [c.component.name for c in plan.components if records_events(c.component)]
        if any(c.component.event_mode for c in plan.components):
            if self.event_rows is not None and model_exchange:
                raise ConfigError(f"[output] events = true with event mode records the rows at FMI 3.0 events; the "
                                  f"rows at the events of model-exchange components ({', '.join(model_exchange)}) "
                                  "are written after each step and would come out of time order: leave "
                                  "[output] events out, or run without event mode")
            self.events = self.step = EventStep(plan, self.failures, self)
            self.python_only = "event mode"
            return
        if self.event_rows is not None:
            if not model_exchange:
                raise ConfigError("[output] events = true records the rows at events: it needs a model-exchange "
                                  "component, or event mode ([experiment] event_mode = true) and an FMU with "
                                  "hasEventMode")
            self.python_only = self.python_only or "[output] events with model exchange"
        self.step = interpreted_step(plan, self.failures) if debug else compile_step(plan, self.failures)

    def finish(self) -> None:
        """After the run (also a failed one), before the components are freed: add the event-mode note."""
        if self.events is not None:
            self.notes.append(self.events.note())

    def _check_sample_period(self, name: str, comp: Component, h: float) -> None:
        """A communication step longer than the sample period a component declares (a parameter sample_period or
        sample_time in s, as the rig's sensor) is probably a mistake: it samples once a step, slower than meant."""
        for key in SAMPLE_PERIODS:
            var = comp.variables.get(key)
            if var is None or var.causality != "parameter" or var.unit != "s":
                continue
            try:
                period = float(comp.get([key])[0])
            except Exception:
                return                       # a component that cannot say its value yet: no note
            if period > 0 and h > period * (1 + 1e-9):
                self.notes.append(f"the communication step of {name} ({h:g} s) is longer than its {key} ({period:g} s):"
                                  f" it samples once a step, {h / period:.3g} times less often than it is meant to; "
                                  f"a step of at most {period:g} s is probably meant")
            return

    def _check_fixed_step(self, name: str, comp: Component, h: float, strict: bool) -> None:
        """FMI 3.0 fixedInternalStepSize is information for the importer, not a constraint: the FMU takes any
        communication step. What it does with a partial internal step (wait for a whole one, as tests/fmus/sampler,
        or interpolate, or take a shorter one) it does not declare, so the note says only what is known;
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
        self.notes.append(f"{name} declares a fixedInternalStepSize of {fixed * 1e3:g} ms; its communication step of "
                          f"{h * 1e3:g} ms is no whole multiple of it, so how its outputs follow depends on how the "
                          "FMU handles the partial internal step (strict_fixed_step = true makes this an error)")

    def _nonfinite(self, i: int) -> None:
        self.failures.nonfinite(i)

    # initialisation ----------------------------------------------------------------------------------
    def initialize(self, observed: Sequence[tuple[str, str]] = (), debug: bool = False) -> None:
        """Connected values handed on (to a fixed point on loops), each component's inputs set before it exits
        initialisation, the initial outputs handed on once more, then the plan and its step."""
        self.observed += [s for s in observed if s not in self.observed]
        self.propagate()
        for name in self.order:
            self.feed(name)
            lifecycle(self.system.component(name), "exit_initialization")
        self.propagate(max_iterations=1)
        self.prepare(debug=debug)

    def start(self) -> None:
        if self.events is not None:
            self.events.start()
        self.refresh()

    def propagate(self, max_iterations: int = 100, rtol: float = 1e-10) -> None:
        """Push connected values downstream in stepping order; iterate until a fixed point on cycles.

        With max_iterations = 1 it is a single pass (after initialisation, to hand on the initial outputs).
        """
        conns = sorted((c for c in self.system.connections if not self.events_only(c)),
                       key=lambda c: self.order.index(c.dst))
        if not conns:
            return
        previous: list[Any] | None = None
        for _ in range(max_iterations):
            values = [self.transfer(c) for c in conns]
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
            if not self.events_only(c):
                self.transfer(c)

    def transfer(self, c: Any) -> Any:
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
        dst = self.system.component(c.dst)
        allowed = checked_items(self.system.component(c.src).variable(c.src_var), dst.variable(c.dst_var))
        if allowed is not None and v not in allowed:
            raise not_an_item(c, allowed, v)
        try:
            dst.set({c.dst_var: v})
        except CosimError:
            raise
        except Exception as exc:
            raise ComponentError(f"component {c.dst!r}: setting {c.dst_var!r} = {v!r} raised {type(exc).__name__}: "
                                 f"{exc}", component=c.dst) from exc
        return v

    def refresh(self) -> None:
        """Read every buffer once (after initialisation), check the values, start the input histories."""
        for i, n in enumerate(self.order):
            for r in self._readers[n]:
                r.fetch()
                try:
                    if r.checked and any(not math.isfinite(r.buffer[j]) for j in range(len(r.buffer))):
                        self._nonfinite(i)
                except TypeError:
                    self._nonfinite(i)
        for m in self.step_plan.linear_moves:
            m.previous[m.dst_index] = m.src[m.src_index] * m.gain + m.offset


def _not_prepared(k: int) -> None:
    raise RuntimeError("the algorithm's step is built by initialize()")
