"""Compiling generated per-step functions: every name they use is bound as a local (a default argument).

The source of each generated function is registered in `linecache` under a unique file name such as
`<cosim-step-3>`, so a traceback through it shows the generated line. The same source is compiled once and keeps
its file name; only the most recent entries are kept (a sweep builds thousands of them).
"""
from __future__ import annotations

import itertools
import linecache
from collections import OrderedDict
from collections.abc import Sequence
from types import CodeType
from typing import Any, Callable

KEEP_SOURCES = 256
_counter = itertools.count(1)
_registered: OrderedDict[str, None] = OrderedDict()
_compiled: OrderedDict[tuple[str, str], tuple[str, CodeType]] = OrderedDict()   # (stem, source) -> its code


def _register(filename: str, src: str) -> None:
    linecache.cache[filename] = (len(src), None, src.splitlines(True), filename)
    _registered[filename] = None
    _registered.move_to_end(filename)
    while len(_registered) > KEEP_SOURCES:
        linecache.cache.pop(_registered.popitem(last=False)[0], None)


def _code(stem: str, src: str) -> tuple[str, CodeType]:
    """The code of `src` under its file name, compiled once: a sweep builds the same step functions run after run
    (compiling them was a sixth of a short run's time)."""
    key = (stem, src)
    hit = _compiled.get(key)
    if hit is None:
        filename = f"<{stem}-{next(_counter)}>"
        hit = _compiled[key] = (filename, compile(src, filename, "exec"))
        while len(_compiled) > KEEP_SOURCES:
            _compiled.popitem(last=False)
    else:
        _compiled.move_to_end(key)
    return hit


def compile_function(name: str, params: Sequence[str], body: Sequence[str], env: dict[str, Any],
                     filename: str = "<cosim-generated>") -> Callable[..., Any]:
    """Build `def name(*params)` from `body` lines; names from `env` become default arguments (fast locals)."""
    bound = ", ".join(f"{k}={k}" for k in env)
    signature = ", ".join([*params, bound] if bound else params)
    lines = "".join(f"    {ln}\n" for ln in body) or "    pass\n"
    src = f"def {name}({signature}):\n{lines}"
    stem = filename[1:-1] if filename.startswith("<") and filename.endswith(">") else filename
    filename, code = _code(stem, src)
    _register(filename, src)
    ns: dict[str, Any] = {}
    exec(code, dict(env), ns)
    fn = ns[name]
    fn.source = src
    return fn
