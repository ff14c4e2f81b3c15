"""C sources of the package (the native kernel, cosim/fmi/me_native.c) compiled with the system C compiler on first
use into shared libraries, cached under a name that holds the hash of the source and flags, in the folder the plant
FMUs are built into ($COSIM_BUILD_DIR, else build/fmus in a source checkout, else ~/.cache/cosim/fmus)."""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from cosim.core.compiler import CompilerNotFound, find_compiler

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-Wall", "-Wextra")
_loaded: dict[Path, ctypes.CDLL] = {}


class NativeUnavailable(Exception):
    """A C library of the package cannot be used here (no compiler, a failed build; for the kernel also a plan it
    cannot run); the text says why."""


def _build_dir() -> Path:
    env = os.environ.get("COSIM_BUILD_DIR")
    if env:
        return Path(env).expanduser()
    repo = Path(__file__).resolve().parents[2]
    if (repo / "pyproject.toml").is_file():
        return repo / "build" / "fmus"
    return Path.home() / ".cache" / "cosim" / "fmus"


_PATHS: dict[tuple, Path] = {}


def library_path(source: Path, prefix: str) -> Path:
    """Where the library built from the current `source` is cached (PREFIX_HASH.so). The source's hash is kept per
    file version (mtime, size) and build folder: every run asks, several times (hashing took 1 ms a call)."""
    st = source.stat()
    key = (source, st.st_mtime_ns, st.st_size, os.environ.get("COSIM_BUILD_DIR"))
    found = _PATHS.get(key)
    if found is None:
        digest = hashlib.sha256(source.read_bytes() + " ".join(CFLAGS).encode()).hexdigest()[:16]
        suffix = ".dll" if sys.platform == "win32" else ".dylib" if sys.platform == "darwin" else ".so"
        found = _PATHS[key] = _build_dir() / f"{prefix}_{digest}{suffix}"
    return found


def _build(path: Path, source: Path) -> None:
    """Compile `source` into `path` (through a temporary file, so concurrent first runs do not collide)."""
    try:
        command = find_compiler()
    except CompilerNotFound as exc:
        raise NativeUnavailable(str(exc)) from None
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        try:
            done = subprocess.run([*command, *CFLAGS, "-shared", str(source), "-o", partial, "-lm"],
                                  capture_output=True, text=True)
        except OSError as exc:
            raise NativeUnavailable(f"could not run the C compiler {command[0]!r}: {exc}") from None
        if done.returncode != 0:
            raise NativeUnavailable(f"compiling {source.name} failed: {done.stderr.strip()[:500]}")
        os.replace(partial, path)
    finally:
        Path(partial).unlink(missing_ok=True)


def load_library(source: Path, prefix: str) -> ctypes.CDLL:
    """The library built from `source` (cached as PREFIX_HASH.so), compiled on first use; NativeUnavailable when
    it cannot be built."""
    path = library_path(source, prefix)
    if path in _loaded:
        return _loaded[path]
    try:
        if not path.is_file():
            _build(path, source)
        lib = ctypes.CDLL(str(path))
    except OSError as exc:        # a folder that cannot be written, a library that does not load
        raise NativeUnavailable(f"{source.name} cannot be built or loaded in {path.parent}: {exc}") from None
    _loaded[path] = lib
    return lib
