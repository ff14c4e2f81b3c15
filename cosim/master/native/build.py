"""The native kernel's library: kernel.c built and cached on first use (cosim.core.c_library), its functions'
C signatures declared."""
from __future__ import annotations

import ctypes
from pathlib import Path

from cosim.core.c_library import NativeUnavailable, load_library

__all__ = ["NativeUnavailable", "SOURCE", "load_kernel"]

SOURCE = Path(__file__).resolve().parent / "kernel.c"


def load_kernel() -> ctypes.CDLL:
    """The kernel library, compiled on first use; NativeUnavailable when it cannot be built."""
    lib = load_library(SOURCE, "cosim_kernel")
    lib.cosim_run.restype = ctypes.c_int32
    lib.cosim_run.argtypes = (ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_int32)
    lib.cosim_format.restype = ctypes.c_int64
    lib.cosim_format.argtypes = (ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_int32, ctypes.c_char_p,
                                 ctypes.c_int64)
    void, i64 = ctypes.c_void_p, ctypes.c_int64
    lib.cosim_format_rows.restype = i64
    lib.cosim_format_rows.argtypes = (void, void, i64, i64, i64, ctypes.c_int32, ctypes.c_char_p, i64)
    lib.cosim_text_set.restype = ctypes.c_int32
    lib.cosim_text_set.argtypes = (void, ctypes.c_char_p, i64, ctypes.c_int32)
    for name in ("cosim_texts_free", "cosim_chunk_reset", "cosim_arena_free"):
        getattr(lib, name).restype = None
    lib.cosim_texts_free.argtypes = (void, i64)
    lib.cosim_chunk_reset.argtypes = lib.cosim_arena_free.argtypes = (void,)
    return lib
