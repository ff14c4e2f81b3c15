"""cosim/core/codegen.py: a generated function's source is compiled once, and a traceback through it keeps its line."""
from __future__ import annotations

import linecache
import traceback

from cosim.core import codegen


def _failing(env_value: float):
    return codegen.compile_function("f", ["x"], ["y = x / scale", "return y + missing"], {"scale": env_value},
                                    filename="<cosim-test>")


def test_the_same_source_is_compiled_once_and_binds_its_own_values():
    f, g = _failing(2.0), _failing(4.0)
    assert f.__code__ is g.__code__                      # one compile for both
    assert f.__defaults__ == (2.0,) and g.__defaults__ == (4.0,)
    other = codegen.compile_function("f", ["x"], ["return x * scale"], {"scale": 3.0}, filename="<cosim-test>")
    assert other.__code__ is not f.__code__ and other(2.0) == 6.0


def _failing_line(fn) -> str:
    try:
        fn(1.0)
    except NameError as exc:
        frame = traceback.extract_tb(exc.__traceback__)[-1]
    return linecache.getline(frame.filename, frame.lineno).strip()


def test_a_generated_line_shows_in_a_traceback_whether_its_code_was_reused_or_not():
    f = _failing(2.0)
    assert _failing_line(_failing(3.0)) == "return y + missing"      # reused code
    for i in range(codegen.KEEP_SOURCES + 10):                         # f's code and source are let go ...
        codegen.compile_function("h", [], [f"return {i}"], {}, filename="<cosim-test>")
    g = _failing(5.0)                                                  # ... and compiled again
    assert g.__code__ is not f.__code__
    assert _failing_line(g) == "return y + missing"
