"""Compiling generated per-step functions: every name they use is bound as a local (a default argument).

The source of each generated function is registered in `linecache` under a unique file name such as
`<cosim-step-3>`, so a traceback through it shows the generated line. Only the most recent entries are
kept (a sweep compiles thousands of them).
"""
from __future__ import annotations

import itertools
import linecache
from collections import deque
from collections.abc import Sequence
from typing import Any, Callable

KEEP_SOURCES = 256
_counter = itertools.count(1)
_registered: deque[str] = deque()


def _register(filename: str, src: str) -> None:
    linecache.cache[filename] = (len(src), None, src.splitlines(True), filename)
    _registered.append(filename)
    while len(_registered) > KEEP_SOURCES:
        linecache.cache.pop(_registered.popleft(), None)


def compile_function(name: str, params: Sequence[str], body: Sequence[str], env: dict[str, Any],
                     filename: str = "<cosim-generated>") -> Callable[..., Any]:
    """Build `def name(*params)` from `body` lines; names from `env` become default arguments (fast locals)."""
    bound = ", ".join(f"{k}={k}" for k in env)
    signature = ", ".join([*params, bound] if bound else params)
    lines = "".join(f"    {ln}\n" for ln in body) or "    pass\n"
    src = f"def {name}({signature}):\n{lines}"
    stem = filename[1:-1] if filename.startswith("<") and filename.endswith(">") else filename
    filename = f"<{stem}-{next(_counter)}>"
    _register(filename, src)
    ns: dict[str, Any] = {}
    exec(compile(src, filename, "exec"), dict(env), ns)
    fn = ns[name]
    fn.source = src
    return fn
