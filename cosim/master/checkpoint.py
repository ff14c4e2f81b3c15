"""A checkpoint of a running system: every component's state and every buffer of the step plan.

Iterative coupling and step-size control try a macro step, judge it and, if it is not good enough, go back to
where it started. Going back means more than the components' own states (FMU get/set state, a Python
component's attributes): the plan's reader buffers hold the outputs the next moves read, the writer buffers the
inputs last set, and linear inputs remember the value moved last. A checkpoint saves all of them and restores
them exactly, so a rejected try leaves no trace.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from cosim.core.errors import ConfigError
from cosim.master.plan import ComponentPlan, LinearMove, StepPlan


def _buffers(c: ComponentPlan) -> list[Any]:
    """The plan's buffers that belong to c: readers, writers, input derivatives and linear-input histories."""
    out: list[Any] = [r.buffer for r in c.reads]
    for w in c.writes:
        out.append(w.buffer)
        for m in w.moves:
            if isinstance(m, LinearMove):
                out += [m.previous, m.derivative]
                break
    return out


def refuse_without_state(plan: StepPlan, names: Sequence[str], why: str) -> None:
    """A ConfigError naming every component among `names` that cannot save and restore its state."""
    cannot = [c.name for c in plan.components if c.name in names and not c.component.can_get_set_state]
    if cannot:
        listed = ", ".join(repr(n) for n in cannot)
        raise ConfigError(f"{why} needs every component involved to save and restore its state; {listed} "
                          f"cannot (canGetAndSetFMUstate is false): switch it off or exclude these components")


class Checkpoint:
    """Save and restore the components of `plan` named in `names` (all when None), with their buffers."""

    def __init__(self, plan: StepPlan, names: Sequence[str] | None = None) -> None:
        chosen = plan.components if names is None else [c for c in plan.components if c.name in set(names)]
        self.components = [c.component for c in chosen]
        seen: set[int] = set()
        self.buffers: list[Any] = []
        for c in chosen:
            for b in _buffers(c):
                if id(b) not in seen:
                    seen.add(id(b))
                    self.buffers.append(b)
        self.states: list[Any] = [None] * len(self.components)
        self.values: list[list[Any]] = [[] for _ in self.buffers]

    def save(self) -> None:
        """Take the current states and buffer values (the states taken before are freed)."""
        for i, comp in enumerate(self.components):
            old, self.states[i] = self.states[i], comp.get_state()
            if old is not None:
                comp.free_state(old)
        for i, b in enumerate(self.buffers):
            self.values[i] = b[:]

    def restore(self) -> None:
        """Put back what save() took; the checkpoint can be restored again."""
        for comp, state in zip(self.components, self.states):
            comp.set_state(state)
        for b, v in zip(self.buffers, self.values):
            b[:] = v

    def free(self) -> None:
        """Release the saved states (FMU states hold memory inside the FMU)."""
        for i, comp in enumerate(self.components):
            if self.states[i] is not None:
                comp.free_state(self.states[i])
                self.states[i] = None
