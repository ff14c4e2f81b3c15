"""Property-based tests (hypothesis): any input to the scenario loader, `--set`, sweep files, metric expressions,
SSP import and the FMU archive checks gives success or exit 2 with a message: never a traceback, a hang or a
file written outside the output folder.

The budget in CI is small (COSIM_FUZZ_EXAMPLES examples per property, default 20); a longer search:

    COSIM_FUZZ_EXAMPLES=2000 python -m pytest tests/test_fuzz.py -q
"""
from __future__ import annotations

import io
import math
import os
import tempfile
import time
import zipfile
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st   # noqa: E402

from cosim.cli import main   # noqa: E402
from cosim.core.errors import CosimError   # noqa: E402
from cosim.studies.metrics import FUNCTIONS, Metric, compile_metric   # noqa: E402
from cosim.studies.sweep import load_sweep, plan   # noqa: E402
from paths import TESTS

DATA = TESTS / "sweep_data"
PYCOMPS = (DATA.parent / "pycomps.py").as_posix()
EXAMPLES = int(os.environ.get("COSIM_FUZZ_EXAMPLES", "20"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                derandomize="COSIM_FUZZ_EXAMPLES" not in os.environ,   # CI: the same examples every time
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])
SLOW = 20.0    # s: far above any example here; more is a hang


@contextmanager
def sandbox():
    """A fresh folder as the working directory; on leaving, asserts nothing was written next to it."""
    parent = Path(tempfile.mkdtemp(prefix="cosim-fuzz-"))
    box = parent / "box"
    box.mkdir()
    old = os.getcwd()
    os.chdir(box)
    try:
        yield box
    finally:
        os.chdir(old)
        outside = [p.name for p in parent.iterdir() if p.name != "box"]
        import shutil
        shutil.rmtree(parent, ignore_errors=True)
        assert outside == [], f"written outside the working folder: {outside}"


def cli(*argv: str, codes: tuple[int, ...] = (0, 2)) -> tuple[int, str]:
    """`cosim ARGV` in this process: (exit code, stderr); a traceback or an internal error fails the test."""
    err, out = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with redirect_stderr(err), redirect_stdout(out):
        try:
            code = main(list(argv))
        except SystemExit as exc:        # argparse: a usage line and "error: ...", exit 2
            code = exc.code
    text = err.getvalue()
    if text.startswith("usage:"):
        text = text[text.index("error:"):]
    assert time.perf_counter() - t0 < SLOW, f"cosim {argv} took {time.perf_counter() - t0:.1f} s"
    assert "Traceback" not in text and "internal error" not in text, text
    assert code in codes, (code, text)
    if code == 2:
        assert text.startswith("error: ") and len(text.strip()) > len("error: "), text
    return code, text


# TOML values and documents -------------------------------------------------------------------------------
floats = st.floats(allow_nan=False, allow_infinity=False) | st.sampled_from([0.0, -1.0, 1e-3, 1e300, -0.0])
scalars = (st.integers(-10**6, 10**6) | floats | st.booleans() | st.text(max_size=12)
           | st.sampled_from(["builtin:nope", "../x.fmu", "/etc/passwd", "../pycomps.py:Constant",
                              f"{PYCOMPS}:Constant", f"{PYCOMPS}:ExactLag", "nan", "src.y -> lag.u"]))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
    st.sampled_from(["value", "T", "K", "fmu", "class", "parameters", "from", "to", "gain", "time", "set",
                     "linspace", "geomspace", "distribution", "low", "high", "expr", "window"]) | st.text(max_size=6),
    inner, max_size=4), max_leaves=12)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').encode("unicode_escape").decode("ascii") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{toml_value(str(k))} = {toml_value(x)}" for k, x in v.items()) + " }"


def document(tables: dict) -> str:
    lines = []
    for key, v in tables.items():
        if not isinstance(v, dict):
            lines.append(f"{toml_value(key)} = {toml_value(v)}")
    for key, v in tables.items():
        if isinstance(v, dict):
            lines.append(f"[{toml_value(key)}]")
            lines += [f"{toml_value(str(k))} = {toml_value(x)}" for k, x in v.items()]
    return "\n".join(lines) + "\n"


components = st.dictionaries(st.sampled_from(["src", "lag", "x", 'a"b', "a,b", "a\nb", "a..b", "y[0,1]"]),
                             st.fixed_dictionaries(
    {"class": st.sampled_from([f"{PYCOMPS}:Constant", f"{PYCOMPS}:ExactLag", f"{PYCOMPS}:Nope", "x.py:Y"])},
    optional={"parameters": st.dictionaries(st.sampled_from(["value", "T", "K", "y", "u", "zz"]), scalars,
                                            max_size=3) | scalars,
              "step_multiplier": scalars, "fmu": scalars | st.sampled_from(["/dev/zero", ".", "s.toml"]),
              "isolate": scalars, "config": scalars, "validate": scalars,
              "source": scalars | st.just("s.toml")}), max_size=3)
experiment = st.fixed_dictionaries({}, optional={
    "start": floats | scalars, "stop": st.floats(0.0, 0.2) | scalars | st.just(1e-280),
    "step": st.floats(1e-3, 0.1) | scalars | st.just(1e-300),
    "algorithm": st.sampled_from(["gauss-seidel", "jacobi", "x"]) | scalars, "order": values,
    "native": scalars, "strict_fixed_step": scalars})


@st.composite
def scenarios(draw) -> str:
    if draw(st.booleans()):
        return draw(st.text(max_size=200))
    head = {"connections": draw(st.lists(st.sampled_from(["src.y -> lag.u", "lag.y -> src.value", "a.b -> c.d",
                                                          "src.y->", ""]) | values, max_size=3))}
    if draw(st.booleans()):
        head[draw(st.text(max_size=8))] = draw(values)
    text = document(head)
    text += document({"experiment": draw(experiment)})
    for name, table in draw(components).items():
        text += document({f"components.{name}": table}).replace('["components.', "[components.").replace('"]\n',
                                                                                                      "]\n", 1)
    if draw(st.booleans()):
        text += document({"output": draw(st.dictionaries(st.sampled_from(["csv", "variables", "every", "precision",
                                                                          "x"]), values, max_size=2))})
    return text


@FUZZ
@given(scenarios())
def test_any_scenario_file_validates_or_exits_2(text):
    with sandbox() as box:
        (box / "s.toml").write_text(text)
        cli("validate", "s.toml")


@settings(max_examples=max(3, EXAMPLES // 2), deadline=None, database=None, derandomize=FUZZ.derandomize,
          suppress_health_check=list(HealthCheck))
@given(scenarios(), st.sampled_from(["out.csv", "s.toml", "sub/o.csv", ".", "out.csv/x.csv"]),
       st.lists(st.sampled_from(["--timeout=inf", "--timeout=nan", "--timeout=5", "--stop-time=0.1", "--no-native",
                                 "--real-time=inf"]), max_size=2, unique=True))
def test_any_scenario_file_runs_or_is_a_message_and_never_overwrites_it(text, output, options):
    with sandbox() as box:
        (box / "s.toml").write_text(text)
        code, err = cli("run", "s.toml", "-o", output, "--quiet", *options, codes=(0, 1, 2))
        assert (box / "s.toml").read_bytes() == text.encode()
        if code == 1:          # a run that failed names what failed, it is not an internal error
            assert err.startswith("error: ")


@FUZZ
@given(st.text(max_size=40) | st.builds(lambda c, v, x: f"{c}.{v}={x}", st.sampled_from(["src", "lag", "nope", ""]),
                                         st.sampled_from(["value", "T", "K", "y", "u", "zz", ""]),
                                         st.text(max_size=12) | floats.map(repr) | st.sampled_from(
                                             ["nan", "inf", "1e400", "-1", "true", "[1, 2]", "{a = 1}", "'x'"])))
def test_any_set_option_validates_or_exits_2(pair):
    with sandbox():
        cli("validate", str(DATA / "lag.toml"), f"--set={pair}")


# sweep files ---------------------------------------------------------------------------------------------
params = st.sampled_from(["lag.K", "lag.T", "src.value", "lag.y", "nope.x", "x", "lag.zz"])
grid_values = (st.lists(scalars, min_size=0, max_size=3)
               | st.builds(lambda k, a, b, n: {k: [a, b, n]}, st.sampled_from(["linspace", "geomspace", "logspace"]),
                           floats, floats, st.integers(-2, 4) | st.sampled_from([10**9, 10**12]))
               | values)
distributions = st.fixed_dictionaries(
    {"distribution": st.sampled_from(["uniform", "normal", "log-uniform", "integers", "choice", "x"])},
    optional={"low": scalars, "high": scalars, "mean": scalars, "std": scalars, "values": values})
metric_texts = st.sampled_from(["last(lag.y)", "rms(lag.y - src.y)", "max(lag.y) * 9**9**9", "10**10**10",
                                "max(", "lag.y", "nope(lag.y)", "col('x')", "integral(lag.y)"]) | st.text(max_size=20)


@st.composite
def sweeps(draw) -> str:
    top = {"scenario": draw(st.sampled_from([(DATA / "lag.toml").as_posix(), "nope.toml"]) | scalars)}
    for key in draw(st.lists(st.sampled_from(["stop_time", "timeout", "per_run_csv", "parquet", "reuse", "output",
                                              "title", "bogus"]), max_size=3, unique=True)):
        top[key] = draw(scalars)
    text = document(top)
    text += document({"grid": draw(st.dictionaries(params, grid_values, max_size=2))})
    if draw(st.booleans()):
        samples = st.integers(-1, 3) | st.sampled_from([10**7, 10**15, 2.0, "3", True])
        text += document({"random": {"samples": draw(samples), "seed": draw(scalars)}})
        text += document({"random.parameters": draw(st.dictionaries(params, distributions | values, max_size=2))}
                         ).replace('["random.parameters"]', "[random.parameters]")
    text += document({"fixed": draw(st.dictionaries(params, scalars, max_size=2))})
    metrics = draw(st.dictionaries(st.sampled_from(["y_end", "e", "case", "1x", "window"]),
                                   metric_texts | values, max_size=3))
    text += document({"metrics": metrics})
    return text


@FUZZ
@given(sweeps())
def test_any_sweep_file_plans_or_is_refused_with_a_message(text):
    with sandbox() as box:
        (box / "sw.toml").write_text(text)
        t0 = time.perf_counter()
        try:
            sweep = load_sweep(box / "sw.toml")
            plan(sweep, box / "out")
        except CosimError as exc:
            assert str(exc)
        assert time.perf_counter() - t0 < SLOW
        assert not (box / "out").exists()          # planning writes nothing


@settings(max_examples=max(3, EXAMPLES // 5), deadline=None, database=None, derandomize=FUZZ.derandomize,
          suppress_health_check=list(HealthCheck))
@given(st.lists(st.sampled_from([1.0, 2.0, -1.0, 0.0]), min_size=1, max_size=3, unique=True),
       st.sampled_from(["last(lag.y)", "max(lag.y) / 0", "percentile(lag.y, 200)", "clip(lag.y)", "lag.y",
                        "max(lag.y) ** 1000"]))
def test_cli_sweeps_of_any_small_design_finish_with_every_run_recorded(ts, expr):
    with sandbox() as box:
        (box / "sw.toml").write_text(f'scenario = "{(DATA / "lag.toml").as_posix()}"\nstop_time = 0.2\n'
                                     f'[grid]\n"lag.T" = {toml_value(ts)}\n[metrics]\nm = {toml_value(expr)}\n')
        code, _ = cli("sweep", "sw.toml", "-o", "out", "--workers", "1", "--quiet", codes=(0, 1, 2))
        if code != 2:      # 1: every run failed (each a row of the summary)
            assert (box / "out" / "summary.csv").exists()
            assert {p.name for p in box.iterdir()} == {"sw.toml", "out"}


# metric expressions --------------------------------------------------------------------------------------
atoms = st.sampled_from(["a.x", "b.y", "time", "col('a.x')", "pi", "inf", "nan", "1", "2.5", "1e308", "0", "10",
                         "9", "-3"]) | floats.map(repr)
names = st.sampled_from(sorted(FUNCTIONS) + ["integral", "col", "eval", "__import__", "x"])


expressions = st.recursive(atoms, lambda inner: st.one_of(
    st.tuples(st.sampled_from(["+", "-", "*", "/", "**", "%", "//", "<", ">=", "==", "and", "or"]), inner, inner).map(
        lambda p: f"({p[1]}) {p[0]} ({p[2]})"),
    st.tuples(names, st.lists(inner, max_size=3)).map(lambda p: f"{p[0]}({', '.join(p[1])})"),
    inner.map(lambda e: f"-({e})"), inner.map(lambda e: f"not ({e})")), max_leaves=25)
T = np.linspace(0.0, 1.0, 2001)
COLUMNS = {"time": T, "a.x": np.sin(T) * 1e3, "b.y": T}


@FUZZ
@given(expressions | st.text(max_size=60))
def test_any_metric_expression_is_refused_or_evaluates_fast(expr):
    t0 = time.perf_counter()
    try:
        m = compile_metric(Metric("m", expr))
    except CosimError as exc:
        assert "metric 'm'" in str(exc)
        return
    finally:
        assert time.perf_counter() - t0 < 2.0
    t0 = time.perf_counter()
    try:
        value = m.evaluate({c: COLUMNS[c] for c in [*m.columns, "time"] if c in COLUMNS})
        assert isinstance(value, float)
    except (ValueError, KeyError):
        pass           # a run failure naming the metric, recorded in the summary (not a hang, not a crash)
    assert time.perf_counter() - t0 < 2.0


# archives: SSP packages and FMUs -------------------------------------------------------------------------
entry_names = st.sampled_from(["SystemStructure.ssd", "modelDescription.xml", "resources/a.fmu", "../escaped.txt",
                               "/abs.txt", "a/../../escaped.txt", "binaries/linux64/m.so", "sources/m.c",
                               "..\\escaped.txt", "C:/x.txt", "dir/", "ok.txt"]) | st.text(
    st.characters(min_codepoint=33, max_codepoint=126), min_size=1, max_size=12)
xml_texts = st.sampled_from([
    '<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}"/>',
    '<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="x"><CoSimulation '
    'modelIdentifier="m"/></fmiModelDescription>',
    '<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}"><CoSimulation '
    'modelIdentifier="/tmp/evil"/></fmiModelDescription>',
    '<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}"><CoSimulation '
    'modelIdentifier="../../evil"/></fmiModelDescription>',
    '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'version="1.0" name="s"><ssd:System name="s"><ssd:Elements><ssd:Component name="c" source="resources/a.fmu"/>'
    '</ssd:Elements></ssd:System></ssd:SystemStructureDescription>',
    '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'version="1.0" name="s"><ssd:System name="s"/></ssd:SystemStructureDescription>',
    '<root/>', '<unclosed', '<!DOCTYPE x [<!ENTITY a "aaaaaaaaaa">]><x>&a;&a;</x>', ""]) | st.text(max_size=80)


def _mark(data: bytes, flag: int, method: int | None) -> bytes:
    """The archive with every central-directory entry flagged (bit 0: encrypted) or given compression `method`
    (9: deflate64), as a tool we do not support would write it."""
    out = bytearray(data)
    i = out.find(b"PK\x01\x02")
    while i >= 0:
        out[i + 8] |= flag
        if method is not None:
            out[i + 10:i + 12] = method.to_bytes(2, "little")
        i = out.find(b"PK\x01\x02", i + 4)
    return bytes(out)


@st.composite
def archives(draw) -> bytes:
    if draw(st.integers(0, 5)) == 0:
        return draw(st.binary(max_size=200))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in draw(st.lists(entry_names, max_size=5, unique=True)):
            body = draw(xml_texts).encode() if name.endswith((".xml", ".ssd")) else draw(st.binary(max_size=40))
            if name.endswith(".fmu"):
                inner = io.BytesIO()
                with zipfile.ZipFile(inner, "w") as fz:
                    fz.writestr("modelDescription.xml", draw(xml_texts))
                body = inner.getvalue()
            zf.writestr(name, body)
    data = buf.getvalue()
    mark = draw(st.sampled_from([None, None, None, (1, None), (0, 9), (0, 99)]))
    if mark is not None:
        data = _mark(data, *mark)
    cut = draw(st.integers(0, 3))
    return data[: len(data) - cut * 7] if cut else data


@FUZZ
@given(archives())
def test_any_ssp_package_loads_or_exits_2_and_extracts_nothing_outside(data):
    with sandbox() as box:
        (box / "p.ssp").write_bytes(data)
        cli("validate", "p.ssp")


@FUZZ
@given(archives())
def test_any_fmu_archive_is_inspected_or_refused_with_exit_2(data):
    with sandbox() as box:
        (box / "m.fmu").write_bytes(data)
        cli("inspect", "m.fmu")
