"""The system's C compiler: the native stepping kernel and the FMU builder compile with it."""
from __future__ import annotations

import os
import shlex
import shutil
from pathlib import Path


class CompilerNotFound(Exception):
    """No C compiler: the text says where it looked."""


def find_compiler() -> list[str]:
    """The compiler command: $CC if set (it must exist), else cc, gcc or clang on PATH."""
    cc = os.environ.get("CC")
    if cc:
        command = shlex.split(cc)
        if command and (shutil.which(command[0]) or Path(command[0]).is_file()):
            return command
        raise CompilerNotFound(f"the C compiler in $CC ({cc!r}) was not found")
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise CompilerNotFound("no C compiler found (looked for $CC, cc, gcc and clang on PATH)")
