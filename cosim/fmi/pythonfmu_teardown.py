"""Releasing the interpreter state of a PythonFMU export library when its instance is freed.

PythonFMU's export library (0.6.5 to 0.7.0 at least) keeps its interpreter state in a static
`std::shared_ptr` and resets it again from a `__attribute__((destructor))` function,
`finalizePythonInterpreter`. At process exit the C++ static destructors run first and free the
pointer's control block; the destructor function then decrements a count inside the freed block.
That write corrupts the heap of the importing process, and glibc aborts in a later free
("corrupted double-linked list", about one `cosim run` in 30 on a loop of PythonFMU FMUs;
PythonFMU issue #228). Calling the library's own exported `finalizePythonInterpreter` once the
instance is freed releases the state while the process is whole and leaves an empty pointer, so
neither exit handler touches freed memory. In a process whose Python was running before the FMU was
loaded (every importer here) the state holds only the library's worker thread, which it joins.
"""
from __future__ import annotations

from typing import Any


def release_python_state(dll: Any) -> None:
    """Call `finalizePythonInterpreter` of the FMU library `dll` (a ctypes CDLL, so without the GIL, which
    the library's worker may need to finish), if the library exports it; other FMUs are left alone."""
    try:
        finalize = dll.finalizePythonInterpreter
    except AttributeError:
        return
    finalize.argtypes, finalize.restype = [], None
    finalize()
