"""The step plan: what one base step does, as data. The algorithm builds it once before the run; the
interpreted step (step.py) runs it as written, the compiled step (compiled_step.py) turns it into code.

Per component, in stepping order: move the connected values into its writer buffers (Write.moves), flush
them (Write.flush), step it (ComponentPlan.step) and refresh its reader buffers (Read.fetch), every
`multiplier` base steps. Gauss-Seidel does this component after component; Jacobi moves and flushes all,
then steps all, then fetches all.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cosim.core.component import Buffer, Component, Fetch, Flush


@dataclass(slots=True)
class Move:
    """One connection into a writer buffer: dst[dst_index] = src[src_index] (* gain + offset if converts)."""

    src: Buffer
    src_index: int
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
    source_ahead: bool = False   # Gauss-Seidel, the source already at t + H: interpolate from its value at t


@dataclass(slots=True)
class Write:
    """One typed writer of a component."""

    buffer: Buffer
    flush: Flush
    moves: list[Move]
    derivative_flush: Flush | None = None


@dataclass(slots=True)
class Read:
    """One typed reader of a component."""

    buffer: Buffer
    fetch: Fetch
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

    @property
    def untyped(self) -> bool:
        """Float outputs in Python lists (they may hold anything: the finite check also catches a TypeError)."""
        return any(r.checked and isinstance(r.buffer, list) for r in self.reads)


@dataclass(slots=True)
class StepPlan:
    t0: float
    h: float
    gauss_seidel: bool
    components: list[ComponentPlan]                      # in stepping order
    slots: dict[tuple[str, str], tuple[Buffer, int]]     # (component, variable) -> where its value sits

    @property
    def linear_moves(self) -> list[LinearMove]:
        return [m for c in self.components for w in c.writes for m in w.moves if isinstance(m, LinearMove)]
