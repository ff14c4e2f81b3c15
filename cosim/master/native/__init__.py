"""The native stepping kernel: the step plan run in C for many base steps per call (kernel.c, built on first use
by build.py, fed by tables.py, driven by runner.py). The interpreted and compiled Python steps stay the
reference; a system the kernel cannot run, or a machine without a C compiler, runs the compiled step, with a
note that says why."""
from __future__ import annotations

from typing import Any

from cosim.master.failures import StepFailures
from cosim.master.native.build import NativeUnavailable
from cosim.master.native.runner import NativeRun
from cosim.master.plan import StepPlan

__all__ = ["NativeRun", "NativeUnavailable", "native_run"]


def native_run(plan: StepPlan, failures: StepFailures, recorder: Any, notes: list[str]) -> NativeRun | None:
    """The kernel for `plan` writing `recorder`'s rows, or None (the compiled Python step runs); a note
    either way."""
    try:
        run = NativeRun(plan, failures)
        run.attach(recorder)
    except NativeUnavailable as exc:
        notes.append(f"native stepping unavailable ({exc}): the compiled Python step runs")
        return None
    called = run.operations.called_back
    native = [c.name for c in plan.components if c.name not in called]
    notes.append(f"native stepping: {', '.join(native) or 'no component'} in C"
                 + (f"; {', '.join(called)} called back from C" if called else ""))
    return run
