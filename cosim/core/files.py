"""Input paths that can be read to their end: a device (/dev/zero), a FIFO or a socket never ends or blocks forever,
so every reader of an input file asks `special_file` first."""
from __future__ import annotations

import stat
from pathlib import Path


def special_file(path: str | Path) -> str | None:
    """What `path` is when it is neither a regular file, a folder nor missing ("a FIFO (named pipe)", "a device",
    "a socket"); None otherwise."""
    try:
        mode = Path(path).stat().st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
