"""The kernel's cached library name: the hash of its source is computed once per file version, and a changed
source gives another library."""
from __future__ import annotations

import hashlib
import os

from cosim.core import c_library


def test_library_path_hashes_a_source_once_per_version(tmp_path, monkeypatch):
    source = tmp_path / "kernel.c"
    source.write_text("int x;\n")
    monkeypatch.setattr(c_library, "_PATHS", {})
    monkeypatch.setenv("COSIM_BUILD_DIR", str(tmp_path / "lib"))
    calls = []
    real = hashlib.sha256

    def counting(data=b""):
        calls.append(len(data))
        return real(data)

    monkeypatch.setattr(c_library.hashlib, "sha256", counting)
    first = c_library.library_path(source, "cosim_kernel")
    assert c_library.library_path(source, "cosim_kernel") == first and len(calls) == 1
    assert first.parent == tmp_path / "lib"
    digest = real(b"int x;\n" + " ".join(c_library.CFLAGS).encode()).hexdigest()[:16]
    assert first.name == f"cosim_kernel_{digest}{first.suffix}"
    source.write_text("int y;\n")
    os.utime(source, ns=(source.stat().st_atime_ns, source.stat().st_mtime_ns + 10**9))
    assert c_library.library_path(source, "cosim_kernel") != first and len(calls) == 2
