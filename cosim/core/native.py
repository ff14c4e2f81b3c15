"""NativeStep: a component's step as a C function that a native stepping kernel calls with no Python in between.

A component offers one through Component.native_step(). The arrays are the component's own storage: its Python
contract (reader/writer/get/set/do_step/get_state/set_state) reads and writes the same arrays, and its Python
do_step calls the same C function, so a Python step and a native kernel drive it alike and give the same numbers.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy


@dataclass(frozen=True)
class NativeStep:
    """A component's step as a C function the native kernel calls directly (no Python in between)."""
    address: int             # int32_t step(double t, double h, double *state, const double *inputs, double *outputs)
                             # returns 0 when fine, else an error code > 0 (see `error`)
    state: numpy.ndarray     # float64, C-contiguous: the component's whole state, owned by the component
    inputs: numpy.ndarray    # float64, one entry per name in input_names; the kernel writes them before a step
    outputs: numpy.ndarray   # float64, one entry per name in output_names; valid after each step and after
                             # exit_initialization
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    error: Callable[[int], str]   # the message for an error code (the engine raises ComponentError with it)
    keep: object = None      # whatever must stay alive for `address` (the numba cfunc object)
    resume: Callable[[int], None] | None = None   # where a code is no error but work for Python (a model-exchange
                             # event): finishes the step the C function returned `code` from, or raises its error
