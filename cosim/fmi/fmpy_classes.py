"""fmpy's FMU classes with their FMI functions declared from a table made once per class.

fmpy's `_loadFunctions` derives each function's ctypes argtypes and restype from its Python wrapper's signature
(`inspect.signature` on some 40 methods) at every instance: about 2 ms of every run's fixed cost, the same for every
instance of a class. `quick(cls)` is a subclass of the same name whose first instance runs fmpy's own
`_loadFunctions` and keeps what it declared; later instances declare the same on their own library.
"""
from __future__ import annotations

from typing import Any

_QUICK: dict[type, type] = {}


def quick(cls: type) -> type:
    """The subclass of the fmpy FMU class `cls` that declares its FMI functions from a table."""
    found = _QUICK.get(cls)
    if found is None:
        table: list[tuple[str, Any, Any, Any]] = []

        def _loadFunctions(self: Any) -> None:
            if not table:
                cls._loadFunctions(self)
                table.extend((name, f.argnames, f.argtypes, f.restype) for name, f in self._functions.items())
                return
            for name, argnames, argtypes, restype in table:
                f = getattr(self.dll, name)
                f.argnames, f.argtypes, f.restype = argnames, argtypes, restype
                self._functions[name] = f

        found = _QUICK[cls] = type(cls.__name__, (cls,), {"_loadFunctions": _loadFunctions,
                                                          "__module__": __name__})
    return found
