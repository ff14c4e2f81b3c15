"""The CSV header is quoted by the rule its values are (RFC 4180), so odd names read back as the columns they head.

Names the engine makes for FMI 3.0 matrix elements (`y[0,1]`), names a Modelica tool exports in FMI 2.0
(`A[1,2]`), a component name with a comma, variable names with a quote, a line break, blanks: each column is read
back with pandas and with the csv module, and holds the values of its own signal, on the native kernel and on the
Python step alike (one file, byte for byte). A component name with a quote or a line break is refused at load.
"""
from __future__ import annotations

import csv
import io
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main

# FMU variable names (FMI 2.0 names are free text; flat naming), each the output of a gain FMU y = (i + 1) u
ODD = ["y[0,1]", "A[1,2]", 'q"uote', "new\nline", "cr\rx", " blank ", "plain"]
MODULE = """
from cosim.core.python_component import PythonComponent


class Ramp(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("t", "output", 0.0)

    def do_step(self, t, h):
        self.t = t + h
"""


def renamed_gain(src: Path, dst: Path, output: str) -> Path:
    """The gain FMU with its output named `output` (XML-escaped) and its input named B[2,1]."""
    xml = output.replace("&", "&amp;").replace('"', "&quot;").replace("\n", "&#10;").replace("\r", "&#13;")
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                data = (data.replace(b'name="u"', b'name="B[2,1]"').replace(b'name="y"', f'name="{xml}"'.encode())
                        .replace(b'variableNamingConvention="structured"', b'variableNamingConvention="flat"'))
            zout.writestr(info.filename, data)
    return dst


@pytest.fixture
def odd_scenario(tmp_path, build_test_fmu) -> Path:
    (tmp_path / "ramp.py").write_text(MODULE)
    text = '[experiment]\nstop = 0.05\nstep = 0.01\n[components."a,b"]\nclass = "ramp.py:Ramp"\n'
    connections = []
    for i, name in enumerate(ODD):
        fmu = renamed_gain(build_test_fmu("gain"), tmp_path / f"gain{i}.fmu", name)
        text += f'[components.g{i}]\nfmu = "{fmu.as_posix()}"\nparameters = {{ k = {i + 1}.0 }}\n'
        if "\n" in name or "\r" in name:      # fmpy's validation refuses them; the recorder must still cope
            text += "validate = false\n"
        connections.append(f'"a,b.t -> g{i}.B[2,1]"')
    path = tmp_path / "odd.toml"
    path.write_text(f"connections = [{', '.join(connections)}]\n" + text)
    return path


def test_every_odd_name_reads_back_as_its_own_column(odd_scenario, tmp_path):
    files = {}
    for flag in ([], ["--no-native"]):
        out = tmp_path / f"out{len(flag)}.csv"
        assert main(["run", str(odd_scenario), "-o", str(out), "--quiet", *flag]) == 0
        files[len(flag)] = out.read_bytes()
    assert files[0] == files[1]
    names = ["time", "a,b.t", *(f"g{i}.{n}" for i, n in enumerate(ODD))]
    text = files[0].decode()
    df = pd.read_csv(io.StringIO(text))
    assert list(df.columns) == names
    rows = list(csv.reader(io.StringIO(text, newline="")))
    assert rows[0] == names and all(len(r) == len(names) for r in rows)
    t = np.round(np.arange(6) * 0.01, 12)
    np.testing.assert_allclose(df["time"], t, atol=1e-15)
    np.testing.assert_allclose(df["a,b.t"], t, atol=1e-15)
    for i, n in enumerate(ODD):    # Gauss-Seidel: each gain steps with the ramp's value at the step's end
        np.testing.assert_allclose(df[f"g{i}.{n}"], (i + 1) * t, rtol=1e-11, err_msg=n)
        np.testing.assert_allclose([float(r[2 + i]) for r in rows[1:]], (i + 1) * t, rtol=1e-11, err_msg=n)


@pytest.mark.parametrize("name", ['a"b', "a\nb", "a\rb", "tab\tx", "a..b"])
def test_a_component_name_with_a_quote_a_line_break_or_an_empty_part_is_refused_at_load(name, tmp_path, capsys):
    key = name.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\r", "\\r").replace("\t", "\\t")
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 0.1\nstep = 0.1\n[components."{key}"]\nclass = "x.py:Y"\n')
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"[components]: component name {name!r} must be" in err, err



def test_any_column_names_read_back_exactly_with_the_csv_module_and_pandas():
    """Property: the header of any names (commas, quotes, CR, LF, blanks, brackets) parses back to those names."""
    pytest.importorskip("hypothesis")
    from hypothesis import given, settings, strategies as st

    from cosim.master.csv_format import csv_header

    names = st.lists(st.text(st.sampled_from('ab,"\r\n []x.'), min_size=1, max_size=6), min_size=1, max_size=4,
                     unique=True)

    @settings(max_examples=25, deadline=None, database=None, derandomize=True)
    @given(names)
    def check(outputs):
        columns = ["time", *(f"c.{n}" for n in outputs)]
        text = csv_header(columns) + ",".join(["0"] * len(columns)) + "\n"
        assert next(csv.reader(io.StringIO(text, newline=""))) == columns
        assert list(pd.read_csv(io.StringIO(text)).columns) == columns

    check()
