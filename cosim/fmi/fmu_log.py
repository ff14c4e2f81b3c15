"""FMU log messages: the FMI 2.0 logger callback routed to its component, and the FMI 3.0 one.

A component receives each message as `log_message(status, text)`, keeps the tail for error reports and counts
the warnings (FMUComponent.log_tail, warnings_note); the status names are cosim.core.component.STATUS.
"""
from __future__ import annotations

import ctypes
import itertools
import weakref
from collections.abc import Callable
from typing import Any

from cosim.core.component import STATUS


def status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


_fmi2_routes: weakref.WeakValueDictionary[int, Any] = weakref.WeakValueDictionary()


_fmi2_tokens = itertools.count(1)


_fmi2_logger: Any = None


def _route_fmi2_log(env: int | None, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    comp = _fmi2_routes.get(env or 0)
    if comp is not None:
        comp.log_message(status, f"[{status_name(status)}] "
                             f"{(message or b'').decode('utf-8', 'replace')}")


def fmi2_callbacks(comp: Any) -> Any:
    """FMI 2 callbacks whose logger routes each message to its component by componentEnvironment.

    One logger function serves the whole process: fmpy's native proxy (which formats printf-style
    arguments) remembers only the last logger registered, so that logger must never change or die.
    """
    global _fmi2_logger
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    if _fmi2_logger is None:
        _fmi2_logger = fmi2CallbackLoggerTYPE(_route_fmi2_log)
    token = next(_fmi2_tokens)
    _fmi2_routes[token] = comp
    cb = fmi2CallbackFunctions()
    cb.logger = _fmi2_logger
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = token
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    except Exception:
        pass
    return cb


def fmi3_logger(logged: Callable[[int, str], None]) -> Callable[..., None]:
    """The logMessage callback of fmi3Instantiate*, sending each message to `logged(status, text)`."""
    def log(env, status, category, message):  # noqa: ANN001
        logged(status, f"[{status_name(status)}] {(message or b'').decode('utf-8', 'replace')}")
    return log
