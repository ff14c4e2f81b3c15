"""The step plan: what one base step does, as an ordered list of typed ops. The algorithm (algorithm.py) builds it
once before the run and puts the ops in its order (Gauss-Seidel or Jacobi); every executor runs that list as it
is: the interpreted step (step.py) in one loop, the compiled step (compiled_step.py) as a few lines per op, the
native kernel (native/tables.py) as one row per op.

The ops of one component: a Move (or LinearMove) per connected input into its writer buffer, a Flush per writer
(and per input-derivative writer), its Step, a Fetch per reader and one Check that its float outputs are finite.
Every op names its component (`comp`, its index in StepPlan.components) and runs every `multiplier` base steps; a
call op (Flush, Step, Fetch) carries the status handling of the component that made it (`status_error`: the
error for an FMI status > 1 of a fast call), so a wrapped component fails alike on every executor.

To add an op: a dataclass here, the ops of a component that use it (ComponentPlan.ops), its run in step.py
(RUN), its lines in compiled_step.py (StepCode.lines) and its kernel row in native/tables.py (Operations).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cosim.core.component import Buffer, Component


@dataclass(slots=True)
class Op:
    comp: int          # the component's index in StepPlan.components
    multiplier: int    # runs every `multiplier` base steps (those k with k % multiplier == 0)


@dataclass(slots=True)
class Move(Op):
    """One connection into a writer buffer: dst[dst_index] = src[src_index] (* gain + offset if converts)."""

    src: Buffer
    src_index: int
    dst: Buffer
    dst_index: int
    gain: float = 1.0
    offset: float = 0.0
    converts: bool = False      # the connection has a gain or an offset (Connection.has_conversion)
    to_bool: bool = False       # a Boolean (a C int in FMI 2.0) into a Python component's list: bool(value)
    connection: Any = None      # the system's Connection it carries (iterative coupling and step control read it)
    allowed: dict[int, str] | None = None   # into an Enumeration: its items (value: name), checked per value


@dataclass(slots=True)
class LinearMove(Move):
    """A Float64 input with input_approximation = "linear": the value and its derivative over the step."""

    previous: list[float] = field(default_factory=list)   # the last value moved, per dst_index (shared per write)
    derivative: Buffer = None
    inv_h: float = 0.0
    source_ahead: bool = False   # the source's fetch runs before this move: interpolate from its value at t


@dataclass(slots=True)
class Call(Op):
    """A call into the component: `fn` is a FastFunction (a C call returning an FMI status) or a Python callable."""

    fn: Callable[..., Any]
    status_error: Callable[[str, int], BaseException]   # the component's: the error for a status > 1


@dataclass(slots=True)
class Flush(Call):
    """Set a writer buffer's values into the component (fn())."""


@dataclass(slots=True)
class Step(Call):
    """Step the component from t by its step (fn(t, H))."""


@dataclass(slots=True)
class Fetch(Call):
    """Get the component's values into a reader buffer (fn())."""

    read: Read = None


@dataclass(slots=True)
class Check(Op):
    """The component's float outputs must be finite (one sum: x - x != 0.0 for a NaN or an infinity among them)."""

    reads: list[Read]
    untyped: bool    # some are in Python lists (they may hold anything: a TypeError is a failed check too)


@dataclass(slots=True)
class Write:
    """One typed writer of a component."""

    buffer: Buffer
    flush: Callable[[], Any]
    moves: list[Move]
    derivative_flush: Callable[[], Any] | None = None


@dataclass(slots=True)
class Read:
    """One typed reader of a component."""

    buffer: Buffer
    fetch: Callable[[], Any]
    names: list[str]
    checked: bool     # a float type: the values are checked to be finite after each fetch


@dataclass(slots=True)
class ComponentPlan:
    index: int
    name: str
    component: Component
    multiplier: int                      # steps every `multiplier` base steps
    h: float                             # its step H = base step * multiplier
    writes: list[Write]
    step: Callable[[float, float], Any]
    reads: list[Read]

    def ops(self) -> tuple[list[Op], list[Op], list[Op]]:
        """Its ops in three phases: inputs (moves and flushes), step, outputs (fetches and the check)."""
        i, m, error = self.index, self.multiplier, self.component.status_error
        inputs: list[Op] = []
        for w in self.writes:
            inputs += w.moves
            inputs.append(Flush(i, m, w.flush, error))
            if w.derivative_flush is not None:
                inputs.append(Flush(i, m, w.derivative_flush, error))
        outputs: list[Op] = [Fetch(i, m, r.fetch, error, r) for r in self.reads]
        checked = [r for r in self.reads if r.checked]
        if checked:
            outputs.append(Check(i, m, checked, any(isinstance(r.buffer, list) for r in checked)))
        return inputs, [Step(i, m, self.step, error)], outputs


@dataclass(slots=True)
class StepPlan:
    t0: float
    h: float
    components: list[ComponentPlan]                      # in stepping order
    ops: list[Op]                                        # one base step, in the algorithm's order
    slots: dict[tuple[str, str], tuple[Buffer, int]]     # (component, variable) -> where its value sits

    @property
    def linear_moves(self) -> list[LinearMove]:
        return [op for op in self.ops if isinstance(op, LinearMove)]
