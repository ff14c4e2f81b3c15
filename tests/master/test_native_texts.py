"""String and Binary outputs of FMUs fetched, recorded and written as CSV in the native kernel
(cosim/master/native/texts.py): the same bytes as the compiled and interpreted Python steps, for awkward texts
(separators, quotes, line breaks, non-ASCII, empty, white space at either end, bytes that are not UTF-8), and the
same errors where the Python step fails (a null pointer, a failing fmi2GetString)."""
from __future__ import annotations

import csv
import io

import pytest
from native_ways import all_ways, run_way
from raw_fmus import RAW, build_all_types, build_raw_fmu

from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent

# odd_strings2.c's TEXTS, as Python's decoder (FMI 2.0 bytes, errors replaced) gives them
TEXTS = [b.decode("utf-8", "replace") for b in (
    b"plain", b"a,b", b'say "hi"', b"two\nlines", b"cr\rhere", b"caf\xc3\xa9 \xe2\x82\xac", b"", b" lead", b"trail ",
    b"\xe3\x80\x80ideographic space", b"nbsp\xc2\xa0", b"\x1f unit separator", b"bad \xff byte", b"cut \xc3",
    b"surrogate \xed\xa0\x80", b"overlong \xc0\xaf", b"plain", b'"', b",", b"emoji \xf0\x9f\x98\x80")]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("texts")
    return build_raw_fmu(RAW / "odd_strings2", d, "2.0"), build_all_types("2.0", d)


def _system(build_test_fmu, fmus, multiplier=1, **odd):
    odd_fmu, all_types = fmus

    def make() -> System:
        system = System()
        system.add(FMUComponent("lag", build_test_fmu("first_order_lag", "2.0"), parameters={"y0": 1.0, "T": 0.1}))
        system.add(FMUComponent("s", odd_fmu, parameters=odd), step_multiplier=multiplier)
        system.add(FMUComponent("x", all_types))
        system.connect("lag.y", "x.Real_input")
        return system
    return make


@pytest.mark.parametrize("hold, multiplier, algorithm, every", [(1, 1, "gauss-seidel", 1), (3, 1, "jacobi", 1),
                                                                (1, 2, "gauss-seidel", 1), (1, 1, "gauss-seidel", 3)])
def test_awkward_strings_are_written_by_the_kernel_as_python_writes_them(build_test_fmu, fmus, tmp_path, hold,
                                                                         multiplier, algorithm, every):
    data, notes, error, _ = all_ways(_system(build_test_fmu, fmus, multiplier, hold=hold), tmp_path,
                                     algorithm=algorithm, every=every)
    assert error is None and notes == ["native stepping: lag, s, x in C"]
    header, *rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
    assert len(rows) == 1 + 30 // every
    text, count = header.index("s.text"), header.index("s.count")
    for r, row in enumerate(rows):
        k = r * every                                   # the row after base step k - 1
        steps = (k + multiplier - 1) // multiplier     # s steps at the base steps 0, m, 2 m, ...
        assert int(row[count]) == steps and row[text] == TEXTS[steps // hold % len(TEXTS)], k
    assert {r[header.index("x.String_output")] for r in rows} == {'a, "quoted" text'}


def test_rows_kept_for_a_dataframe_hold_the_texts(build_test_fmu, fmus, tmp_path):
    native = run_way(_system(build_test_fmu, fmus), tmp_path, "native", keep=True)
    compiled = run_way(_system(build_test_fmu, fmus), tmp_path, "compiled", keep=True)
    assert native[0] == compiled[0] and native[2] is None
    frame = native[3].recorder.dataframe()
    assert list(frame["s.text"]) == [TEXTS[k % len(TEXTS)] for k in range(31)]
    assert frame.equals(compiled[3].recorder.dataframe())


@pytest.mark.parametrize("odd, message", [({"null_at": 5}, "cannot record s.text (String): the value None is not of "
                                                           "that type"),
                                          ({"fail_at": 5}, "getString failed")])
def test_a_string_the_kernel_cannot_take_fails_the_run_as_the_python_step(build_test_fmu, fmus, tmp_path, odd,
                                                                          message):
    data, _, error, _ = all_ways(_system(build_test_fmu, fmus, **odd), tmp_path)
    assert message in error
    assert data.count(b"\n") - data.count(b"two\nlines") == 6     # the header, the start and the 4 steps before


@pytest.mark.parametrize("precision, keep", [(6, False), (12, False), (6, True)])
def test_fmi3_texts_beside_every_integer_width_and_float32(build_test_fmu, tmp_path, precision, keep):
    """FMI 3.0 String and Binary outputs beside Float32 (at 12 digits Python writes it, as the shortest text of the
    Float32, so the chunk is formatted in Python), integers of several widths, Boolean and Enumeration."""
    at3 = build_all_types("3.0", tmp_path)

    def make() -> System:
        system = System()
        system.add(FMUComponent("lag", build_test_fmu("first_order_lag", "3.0"), parameters={"y0": 1.0, "T": 0.1}))
        system.add(FMUComponent("x", at3))
        return system
    record = ["lag.y"] + [f"x.{t}_output" for t in ("Float32", "Int8", "UInt16", "Int64", "Boolean", "String",
                                                     "Binary", "Enumeration")]
    data, notes, error, execution = all_ways(make, tmp_path, record=record, precision=precision, keep=keep)
    assert error is None and notes == ["native stepping: lag, x in C"]
    if keep:
        frame = execution.recorder.dataframe()
        assert frame.equals(run_way(make, tmp_path, "compiled", record=record, precision=precision,
                                    keep=True)[3].recorder.dataframe())
        assert set(frame["x.Binary_output"]) == {bytes([0, 1, 255])}
    header, *rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
    assert len(rows) == 31 and {r[header.index("x.Binary_output")] for r in rows} == {"0001ff"}
