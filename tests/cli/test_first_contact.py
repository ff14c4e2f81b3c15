"""A new user's first minutes (issue 23): an FMU or a non-UTF-8 file where a scenario goes, `cosim run X.fmu`,
missing files, --set on a connected input, unwritable outputs, --real-time before the scenario, the messages."""
from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from paths import TESTS

from cosim.cli import main

LAG = f"""
connections = ["src.y -> lag.u"]

[experiment]
stop = 1.0
step = 0.1

[components.src]
class = "{TESTS / 'pycomps.py'}:Constant"
parameters = {{ value = 2.0 }}

[components.lag]
class = "{TESTS / 'pycomps.py'}:ExactLag"
"""


@pytest.fixture
def lag(tmp_path: Path) -> Path:
    path = tmp_path / "lag.toml"
    path.write_text(LAG)
    return path


def _refused(capsys, argv: list[str], *fragments: str, code: int = 2) -> str:
    assert main(argv) == code
    err = capsys.readouterr().err
    assert "internal error" not in err and "Traceback" not in err, err
    for f in fragments:
        assert f in err, (f, err)
    return err


@pytest.mark.parametrize("command", ["run", "validate"])
def test_set_on_a_connected_input_is_refused(lag, tmp_path, capsys, command):
    _refused(capsys, [command, str(lag), "--set", "lag.u=5", *(["-o", str(tmp_path / "x.csv")] if command == "run"
                                                                 else [])],
             "--set lag.u=5", "driven by the connection from src.y")
    assert not (tmp_path / "x.csv").exists()


def test_set_on_an_unconnected_parameter_still_works(lag, tmp_path, capsys):
    assert main(["run", str(lag), "--set", "src.value=3", "-o", str(tmp_path / "x.csv"), "--quiet"]) == 0
    assert pd.read_csv(tmp_path / "x.csv")["src.y"].iloc[-1] == 3.0


@pytest.fixture(scope="module")
def gain_fixed_step(build_test_fmu, tmp_path_factory) -> Path:
    """The FMI 3.0 gain (y = k u, direct feedthrough) declaring fixedInternalStepSize = 10 ms."""
    from patched_fmus import patch_model_description

    return patch_model_description(build_test_fmu("gain", "3.0"), tmp_path_factory.mktemp("g") / "gain_fixed.fmu",
                                   lambda d: d.replace(b"<CoSimulation", b'<CoSimulation fixedInternalStepSize="0.01"',
                                                       1))


def _clock_into(fmu: Path, tmp_path: Path) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f"""connections = ["clock.y -> g.u"]
[experiment]
stop = 1.0
step = 0.001
[experiment.step_control]
tolerance = 0.2
min_step = 1e-4
max_step = 0.1
[components.clock]
class = "{TESTS / 'pycomps.py'}:Clock"
[components.g]
fmu = "{fmu}"
""")
    return path


def test_step_control_holds_only_an_fmu_that_cannot_take_variable_steps_and_says_so(gain_fixed_step, tmp_path,
                                                                                   capsys):
    from patched_fmus import patch_model_description

    fixed = patch_model_description(gain_fixed_step, tmp_path / "gain_fixed_only.fmu", lambda d: d.replace(
        b'canHandleVariableCommunicationStepSize="true"', b'canHandleVariableCommunicationStepSize="false"', 1))
    assert main(["run", str(_clock_into(fixed, tmp_path)), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    assert ("stepped by their fixedInternalStepSize with inputs held in between, as they cannot handle variable "
            "steps: g (every 10 ms)") in capsys.readouterr().out


def test_step_control_neither_pins_nor_holds_an_fmu_with_a_fixed_internal_step(gain_fixed_step, tmp_path, capsys):
    """fixedInternalStepSize is no sample time: the FMU takes every controlled step and follows its input (the
    gain's output is its input, the clock's t + h, in every row), and the steps grow past 10 ms."""
    assert main(["run", str(_clock_into(gain_fixed_step, tmp_path)), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    df = pd.read_csv(tmp_path / "o.csv")
    assert (df["g.y"] - df["time"]).abs().max() < 1e-12
    assert df["time"].diff().max() > 0.05


def test_simulation_writes_no_csv_unless_asked(tmp_path):
    """Simulation and run_scenario write no file by default (one overwrote a user's results/...csv)."""
    from cosim import Simulation, load_scenario, run_scenario

    path = tmp_path / "lag.toml"
    path.write_text(LAG + '\n[output]\ncsv = "kept.csv"\n')
    (tmp_path / "kept.csv").write_text("the user's own results\n")
    with Simulation(load_scenario(path)) as sim:
        sim.run()
    df = run_scenario(load_scenario(path))
    assert (tmp_path / "kept.csv").read_text() == "the user's own results\n"
    with Simulation(load_scenario(path), csv=tmp_path / "asked.csv") as sim:
        sim.run()
    assert pd.read_csv(tmp_path / "asked.csv")["lag.y"].iloc[-1] == pytest.approx(df["lag.y"].iloc[-1], rel=1e-11)
    run_scenario(load_scenario(path), csv=True)
    assert pd.read_csv(tmp_path / "kept.csv")["lag.y"].iloc[-1] == pytest.approx(df["lag.y"].iloc[-1], rel=1e-11)


def test_advance_to_a_past_time_is_an_error(lag):
    from cosim import ConfigError, Simulation, load_scenario

    with Simulation(load_scenario(lag)) as sim:
        sim.advance_to(0.5)
        with pytest.raises(ConfigError, match=r"advance_to\(0.2\): the simulation is already at t = 0.5 s"):
            sim.advance_to(0.2)
        sim.advance_to(0.5)          # the present is not the past
        assert sim.time == pytest.approx(0.5)


# an FMU where a scenario goes ------------------------------------------------------------------------------
def _fmpy_agrees(fmu: Path, csv: Path, start_values: dict | None = None) -> None:
    """The CSV of `cosim run FMU` against fmpy.simulate_fmu on the same FMU and DefaultExperiment."""
    import fmpy
    import numpy as np

    reference = fmpy.simulate_fmu(str(fmu), start_values=start_values or {})
    df = pd.read_csv(csv)
    np.testing.assert_allclose(df["time"], reference["time"], rtol=0, atol=1e-12)
    for name in reference.dtype.names[1:]:
        ref = reference[name].astype(float)
        np.testing.assert_allclose(df[f"{fmu.stem}.{name}"], ref, rtol=1e-10, atol=1e-12 * max(1.0, abs(ref).max()))


@pytest.mark.parametrize("model,version,values", [("dahlquist", "2.0", {}), ("first_order_lag", "3.0", {"u": 1.0}),
                                                  ("counter", "3.0", {"increment": 3})])
def test_run_an_fmu_alone_as_fmpy_simulate_does(build_test_fmu, tmp_path, capsys, model, version, values):
    fmu = build_test_fmu(model, version)
    csv = tmp_path / "out.csv"
    sets = [a for k, v in values.items() for a in ("--set", f"{fmu.stem}.{k}={v}")]
    assert main(["run", str(fmu), "-o", str(csv), "--quiet", *sets]) == 0
    assert f"{fmu.name}: 1 component" in capsys.readouterr().out
    _fmpy_agrees(fmu, csv, values)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_run_a_plant_fmu_alone_as_fmpy_simulate_does(tmp_path, version):
    from cosim.fmi.resolvers import resolve_fmu

    fmu = resolve_fmu("builtin:hydraulic_servo", version, tmp_path)
    target = str(fmu) if version == "3.0" else "builtin:hydraulic_servo"     # the FMI 2.0 build, as cosim inspect
    assert main(["run", target, "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    _fmpy_agrees(fmu, tmp_path / "o.csv")


def _without_step_size(build_test_fmu, tmp_path: Path, fixed: str | None) -> Path:
    from patched_fmus import patch_model_description

    def edit(xml: bytes) -> bytes:
        xml = xml.replace(b' stepSize="0.1"', b"")
        return xml.replace(b"<CoSimulation", f'<CoSimulation fixedInternalStepSize="{fixed}"'.encode(), 1) if fixed \
            else xml
    return patch_model_description(build_test_fmu("dahlquist", "3.0"), tmp_path / "nostep.fmu", edit)


@pytest.mark.parametrize("fixed,step,note", [("0.025", 0.025, "the FMU's fixedInternalStepSize"),
                                             (None, 0.002, "chosen as FMPy does")])
def test_the_step_of_an_fmu_without_a_step_size(build_test_fmu, tmp_path, capsys, fixed, step, note):
    """No DefaultExperiment stepSize: the fixedInternalStepSize, else FMPy's automatic step (1 s -> 2 ms, as
    fmpy's auto_interval), each with a note."""
    fmu = _without_step_size(build_test_fmu, tmp_path, fixed)
    assert main(["run", str(fmu), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"step {step:g} s" in out and note in out
    assert pd.read_csv(tmp_path / "o.csv")["time"].diff().iloc[1] == pytest.approx(step)


def test_the_automatic_step_is_fmpys():
    from fmpy.simulation import auto_interval

    from cosim.formats.fmu_scenario import automatic_step

    for span in (0.1, 0.3, 1.0, 2.0, 3.5, 10.0, 60.0, 1000.0):
        assert automatic_step(span) == pytest.approx(auto_interval(span), rel=1e-12), span


def test_run_an_fmu_with_plot_stop_time_and_validate_and_graph(build_test_fmu, tmp_path, capsys):
    fmu = build_test_fmu("first_order_lag", "2.0")
    csv = tmp_path / "lag.csv"
    assert main(["run", str(fmu), "-o", str(csv), "--quiet", "--stop-time", "2", "--plot"]) == 0
    assert (tmp_path / "lag.png").stat().st_size > 1000
    assert pd.read_csv(csv)["time"].iloc[-1] == 2.0
    assert main(["validate", str(fmu)]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["graph", str(fmu), "-o", str(tmp_path / "g.dot")]) == 0
    assert "first_order_lag" in (tmp_path / "g.dot").read_text()


@pytest.mark.parametrize("command", ["run", "validate", "graph"])
@pytest.mark.parametrize("content,fragment", [(b"# caf\xe9 au lait\n[experiment]\nstop = 1.0\n",
                                               "line 1: byte 0xe9 is not UTF-8"),
                                              (b"\x7fELF\x02\x01\x00\x00\x00\x00\xff\xfe", "is a binary file"),
                                              (b"PK\x03\x04\x14\x00\x00\x00\xc1\xff", "is a zip archive")],
                         ids=["latin-1", "binary", "zip"])
def test_a_file_that_is_not_utf8_text_where_a_scenario_goes(tmp_path, capsys, command, content, fragment):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    out = ["-o", str(tmp_path / "o.png")] if command == "graph" else []
    _refused(capsys, [command, str(path), *out], str(path), fragment)


def test_a_missing_fmu_is_a_missing_file_with_did_you_mean(build_test_fmu, tmp_path, capsys):
    import shutil

    shutil.copy(build_test_fmu("dahlquist", "2.0"), tmp_path / "dahlquist.fmu")
    (tmp_path / "s.toml").write_text('[components.m]\nfmu = "dahlquis.fmu"\n')      # no stop, no step
    err = _refused(capsys, ["run", str(tmp_path / "s.toml")], "dahlquis.fmu' does not exist",
                   "did you mean", "dahlquist.fmu")
    assert "DefaultExperiment" not in err
    _refused(capsys, ["run", str(tmp_path / "dahlquis.fmu")], "does not exist", "dahlquist.fmu")


@pytest.mark.parametrize("name", ["nosuch.ssp", "nosuch.toml"])
def test_validate_a_missing_file_says_file_not_found(tmp_path, capsys, name):
    _refused(capsys, ["validate", str(tmp_path / name)], "file not found")


@pytest.mark.parametrize("where", ["/proc/x.csv", "/proc/sub/x.csv"])
@pytest.mark.parametrize("command", ["run", "graph", "plot"])
def test_an_unwritable_output_is_refused_before_anything_runs(lag, tmp_path, capsys, command, where):
    where = where.replace(".csv", ".png") if command != "run" else where
    if command == "plot":
        assert main(["run", str(lag), "-o", str(tmp_path / "x.csv"), "--quiet"]) == 0
        capsys.readouterr()
    argv = {"run": ["run", str(lag)], "graph": ["graph", str(lag)], "plot": ["plot", str(tmp_path / "x.csv")]}
    _refused(capsys, [*argv[command], "-o", where], f"-o {where}: cannot be written")


@pytest.mark.parametrize("spelling,factor", [(["--real-time"], 1.0), (["--real-time", "4"], 4.0),
                                             (["--real-time=4"], 4.0), (["--real-time-factor", "4"], 4.0)])
def test_real_time_before_the_scenario_keeps_the_path(lag, tmp_path, capsys, monkeypatch, spelling, factor):
    import cosim.master.real_time as real_time

    seen = []
    original = real_time.RealTimePacer.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        seen.append(self)
    monkeypatch.setattr(real_time.RealTimePacer, "__init__", spy)
    assert main(["run", *spelling, str(lag), "-o", str(tmp_path / "x.csv"), "--quiet", "--stop-time", "0.2"]) == 0
    assert "real time" in capsys.readouterr().out
    assert [p.factor for p in seen] == [factor]


# messages ---------------------------------------------------------------------------------------------------
FAILS_AT = '''
from cosim.core.python_component import PythonComponent


class FailsAt(PythonComponent):
    def __init__(self, name):
        super().__init__(name)
        self.declare("y", "output", 0.0)

    def do_step(self, t, h):
        if t + h > 0.1 + 1e-12:
            raise RuntimeError(f"diverged at t = {t + h:g} s")
        self.y = t + h
'''


@pytest.mark.parametrize("native", [True, False])
def test_one_row_and_no_doubled_time_in_a_failure(tmp_path, capsys, native):
    (tmp_path / "fails.py").write_text(FAILS_AT)
    (tmp_path / "s.toml").write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\nnative = {str(native).lower()}\n'
                                     f'[components.f]\nclass = "fails.py:FailsAt"\n')
    err = _refused(capsys, ["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "o.csv"), "--quiet"],
                   "diverged at t = 0.2 s", code=1)
    assert err.count("at t =") == 1, err
    assert "2 rows computed before the failure are in" in err      # t = 0 and 0.1
    (tmp_path / "s.toml").write_text((tmp_path / "s.toml").read_text().replace("0.1 + 1e-12", "0.0"))
    (tmp_path / "fails.py").write_text(FAILS_AT.replace("0.1 + 1e-12", "0.0"))
    err = _refused(capsys, ["run", str(tmp_path / "s.toml"), "-o", str(tmp_path / "o.csv"), "--quiet"], code=1)
    assert "1 row computed before the failure is in" in err


def test_the_real_time_factor_of_a_short_run_is_not_zero():
    from cosim.cli.run import _factor

    assert [_factor(r) for r in (0.0042, 0.05, 1.0, 2.345, 17.94, 1234.5)] == \
        ["0.0042x", "0.05x", "1x", "2.3x", "18x", "1234x"]


# did you mean ----------------------------------------------------------------------------------------------
def test_a_case_only_typo_suggests_the_one_name(lag, tmp_path, capsys):
    from cosim.core.errors import did_you_mean

    assert did_you_mean("F_l", ["F_d", "F_L", "F_s", "F_f", "F_c"]) == " (did you mean 'F_L'?)"
    _refused(capsys, ["validate", str(lag), "--set", "lag.t=2"], "has no variable 't' (did you mean 'T'?)")


SOURCE = """
[experiment]
stop = 1.0
step = 0.5
[components.d]
source = "{file}"
"""


def test_a_missing_data_file_suggests_the_nearby_one(tmp_path, capsys):
    (tmp_path / "gait.csv").write_text("time,y\n0,1\n1,2\n")
    (tmp_path / "s.toml").write_text(SOURCE.format(file="giat.csv"))
    _refused(capsys, ["validate", str(tmp_path / "s.toml")], "giat.csv' not found", "did you mean", "gait.csv")


def test_a_semicolon_separated_csv_gets_a_hint(tmp_path, capsys):
    (tmp_path / "gait.csv").write_text("time;y\n0;1,5\n1;2,5\n")
    (tmp_path / "s.toml").write_text(SOURCE.format(file="gait.csv"))
    _refused(capsys, ["validate", str(tmp_path / "s.toml")], "is separated by ';'", "save it with ','")


# notes where a run is probably a mistake -------------------------------------------------------------------
@pytest.mark.parametrize("step,noted", [(0.5, True), (1e-3, False)])
def test_a_step_above_a_sample_period_gets_a_note(tmp_path, capsys, step, noted):
    from paths import ROOT

    (tmp_path / "s.toml").write_text(f'[experiment]\nstop = 1.0\nstep = {step}\n[components.sensor]\n'
                                     f'config = "{ROOT / "components" / "sensor_ideal.toml"}"\n')
    assert main(["validate", str(tmp_path / "s.toml")]) == 0
    note = ("the communication step of sensor (0.5 s) is longer than its sample_period (0.001 s): it samples once a "
            "step, 500 times less often")
    assert (note in capsys.readouterr().out) == noted


def test_a_huge_csv_gets_a_note(lag, tmp_path, capsys, monkeypatch):
    (tmp_path / "tiny.toml").write_text(LAG.replace("step = 0.1", "step = 1e-9"))
    assert main(["validate", str(tmp_path / "tiny.toml")]) == 0
    assert "the CSV will hold about 1e+09 rows x 3 columns, some 57 GB" in capsys.readouterr().out
    assert main(["validate", str(lag)]) == 0
    assert "the CSV will hold" not in capsys.readouterr().out
    import cosim.cli.run

    monkeypatch.setattr(cosim.cli.run, "LARGE_CSV", 100)       # the run says it before it starts, on stderr
    assert main(["run", str(lag), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
    assert "note: the CSV will hold about 11 rows x 3 columns" in capsys.readouterr().err


# the test suite on a loaded machine ------------------------------------------------------------------------
def test_every_process_a_test_starts_is_ended_by_its_teardown():
    """A test starts long-lived processes with the `spawn` fixture (conftest.py), which kills them when the test
    ends, also after a failed assertion; subprocess.run ends its own at its timeout."""
    popen = "subprocess." + "Popen("
    offenders = [str(p.relative_to(TESTS)) for p in TESTS.rglob("*.py")
                 if p.name != "conftest.py" and popen in p.read_text()]
    assert offenders == []


def test_the_docs_block_budget_scales_with_the_load(monkeypatch):
    import os

    from cli import test_docs

    monkeypatch.setattr(os, "getloadavg", lambda: (8.0, 8.0, 8.0))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert test_docs.block_timeout() == 4 * test_docs.TIMEOUT
    monkeypatch.setattr(os, "getloadavg", lambda: (0.5, 0.5, 0.5))
    assert test_docs.block_timeout() == test_docs.TIMEOUT
