"""Compiling generated per-step functions: every name they use is bound as a local (a default argument)."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Callable


def compile_function(name: str, params: Sequence[str], body: Sequence[str], env: dict[str, Any],
                     filename: str = "<cosim-generated>") -> Callable[..., Any]:
    """Build `def name(*params)` from `body` lines; names from `env` become default arguments (fast locals)."""
    bound = ", ".join(f"{k}={k}" for k in env)
    signature = ", ".join([*params, bound] if bound else params)
    lines = "".join(f"    {ln}\n" for ln in body) or "    pass\n"
    src = f"def {name}({signature}):\n{lines}"
    ns: dict[str, Any] = {}
    exec(compile(src, filename, "exec"), dict(env), ns)
    fn = ns[name]
    fn.source = src
    return fn
