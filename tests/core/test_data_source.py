"""The data source: a recorded time series played as outputs (hold, linear, repeat), from Python, TOML and the CLI."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim import System
from cosim.core.data_source import DataSource
from cosim.core.errors import ConfigError
from cosim.master.simulation import run_scenario
from cosim.formats.load import load_scenario
from cosim.master.simulation import simulate
from paths import ROOT

DATA = pd.DataFrame({"time": [0.0, 1.0, 2.0, 4.0], "angle": [0.0, 1.0, 3.0, -1.0], "current": [1.0, 2.0, 4.0, 8.0]})


def _play(interpolation: str, repeat: bool, stop: float, step: float = 0.25, start: float = 0.0) -> pd.DataFrame:
    system = System()
    system.add(DataSource("d", DATA, interpolation=interpolation, repeat=repeat))
    return simulate(system, start=start, stop=stop, step=step)


def _hold(t: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    return values[np.searchsorted(times, t, side="right") - 1]


@pytest.mark.parametrize("column", ["angle", "current"])
def test_hold_and_linear_match_the_samples_exactly(column: str) -> None:
    times, values = DATA["time"].to_numpy(), DATA[column].to_numpy()
    hold = _play("hold", False, 4.0)
    np.testing.assert_array_equal(hold[f"d.{column}"], _hold(hold["time"].to_numpy(), times, values))
    linear = _play("linear", False, 4.0)
    np.testing.assert_array_equal(linear[f"d.{column}"], np.interp(linear["time"], times, values))
    assert linear["d.angle"].iloc[2] == 0.5 and linear["d.angle"].iloc[14] == 0.0   # t = 0.5, t = 3.5


def test_repeat_plays_the_series_periodically() -> None:
    times, values = DATA["time"].to_numpy(), DATA["angle"].to_numpy()
    for interpolation in ("hold", "linear"):
        out = _play(interpolation, True, 12.0)
        t = out["time"].to_numpy()
        tau = np.mod(t, 4.0)                       # period = last time - first time; the last row closes a cycle
        ref = np.interp(tau, times, values) if interpolation == "linear" else _hold(tau, times, values)
        np.testing.assert_array_equal(out["d.angle"], ref)
        assert out["d.angle"].iloc[-1] == 0.0 and out["d.angle"].iloc[16] == 0.0   # t = 12 and t = 4: a new cycle


def test_repeat_with_a_start_inside_a_later_cycle_and_offset_times() -> None:
    frame = DATA.assign(time=DATA["time"] + 10.0)
    system = System()
    system.add(DataSource("d", frame, interpolation="linear", repeat=True))
    out = simulate(system, start=17.0, stop=19.0, step=0.5)   # 17 s is 3 s into the second cycle (from 14 s)
    np.testing.assert_array_equal(out["d.angle"], np.interp(np.mod(out["time"] - 10.0, 4.0), DATA["time"], DATA["angle"]))


def test_state_restore_rewinds_the_index() -> None:
    src = DataSource("d", DATA, interpolation="linear")
    src.setup(0.0, 4.0)
    src.exit_initialization()
    step = src.stepper()
    step(0.0, 0.5)
    saved = src.get_state()
    step(0.5, 3.0)
    assert src.angle == 0.0 and src._i == 2
    src.set_state(saved)
    step(0.5, 0.5)
    assert src.angle == 1.0


def test_outputs_declare_units_and_the_connection_check_uses_them(tmp_path: Path) -> None:
    src = DataSource("d", DATA, columns={"phi": "angle"}, units={"phi": "rad"})
    assert list(src.variables) == ["phi"] and src.variables["phi"].unit == "rad"
    sys.path.insert(0, str(ROOT / "tests"))
    from pycomps import ExactLag

    system = System()
    system.add(src)
    system.add(ExactLag("lag"))   # its input is in V
    with pytest.raises(ConfigError, match="unit"):
        system.connect("d.phi", "lag.u")


@pytest.mark.parametrize("kwargs, frame, message", [
    ({"columns": ["angel"]}, DATA, "no column 'angel'.*did you mean 'angle'"),
    ({"time_column": "t"}, DATA, "no time column 't'"),
    ({"interpolation": "cubic"}, DATA, "interpolation 'cubic' is not one of"),
    ({"units": {"angel": "rad"}}, DATA, "units: no output 'angel'"),
    ({}, DATA.assign(time=[0.0, 2.0, 1.0, 4.0]), r"time must not decrease: row 3 \(time = 1.0\) comes before row 2"),
    ({}, DATA.assign(angle=[0.0, "x", 1.0, 2.0]), "column 'angle', row 2: 'x' is not a finite number"),
    ({}, DATA.rename(columns={"angle": "gait angle"}), "cannot be an output name"),
])
def test_bad_data_is_a_clear_error(kwargs: dict, frame: pd.DataFrame, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        DataSource("d", frame, **kwargs)


def test_a_run_past_the_data_without_repeat_or_before_it_is_refused() -> None:
    src = DataSource("d", DATA)
    with pytest.raises(ConfigError, match="ends at t = 4 s but the run goes to 5 s; set repeat = true"):
        src.setup(0.0, 5.0)
    with pytest.raises(ConfigError, match="starts at t = 0 s, after the run's start"):
        src.setup(-1.0, 2.0)
    DataSource("d", DATA, repeat=True).setup(0.0, 1e6)


SCENARIO = """
connections = ["gait.phi -> lag.u"]

[experiment]
start = 0.0
stop = 6.0
step = 0.5

[components.gait]
source = "data/gait.csv"
columns = { phi = "angle" }
interpolation = "linear"
repeat = true
units = { phi = "V" }

[components.lag]
class = "pycomps:Gain"
parameters = { k = 2.0 }

[output]
variables = ["gait.phi", "lag.y"]
"""


def _scenario(tmp_path: Path, text: str = SCENARIO) -> Path:
    (tmp_path / "data").mkdir(exist_ok=True)
    DATA.to_csv(tmp_path / "data" / "gait.csv", index=False)
    path = tmp_path / "scenario.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_toml_source_is_relative_to_the_scenario_file(tmp_path: Path) -> None:
    df = run_scenario(load_scenario(_scenario(tmp_path)), csv=False)
    ref = np.interp(np.mod(df["time"], 4.0), DATA["time"], DATA["angle"])
    np.testing.assert_array_equal(df["gait.phi"], ref)


@pytest.mark.parametrize("old, new, message", [
    ('source = "data/gait.csv"', 'source = "data/gate.csv"', "data file .*gate.csv' not found"),
    ('source = "data/gait.csv"', 'source = "data/gait.csv"\nclass = "pycomps:Gain"', "give one of 'fmu', 'class' or 'source'"),
    ('repeat = true', 'repeat = "yes"', "repeat must be true or false"),
    ('[components.lag]\n', '[components.lag]\ninterpolation = "linear"\n', "'interpolation' is an option of a data source"),
    ('repeat = true', 'repeat = false', "ends at t = 4 s but the run goes to 6 s"),
])
def test_toml_errors_name_the_file_and_key(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = _scenario(tmp_path, SCENARIO.replace(old, new))
    with pytest.raises(ConfigError, match=message):
        run_scenario(load_scenario(path), csv=False)


def test_parquet_needs_pyarrow_or_plays_like_csv(tmp_path: Path) -> None:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        (tmp_path / "x.parquet").write_bytes(b"PAR1")
        with pytest.raises(ConfigError, match="needs pyarrow"):
            DataSource("d", tmp_path / "x.parquet")
        return
    DATA.to_parquet(tmp_path / "x.parquet")
    src = DataSource("d", tmp_path / "x.parquet", interpolation="linear")
    assert src.value_at(1.5) == {"angle": 2.0, "current": 3.0}


def test_cli_runs_the_replay_example_and_records_the_data_exactly(tmp_path: Path) -> None:
    out = tmp_path / "replay.csv"
    result = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "scenarios/replay_valve_current.toml",
                             "-o", str(out), "--quiet"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    data = pd.read_csv(ROOT / "scenarios" / "data" / "valve_current.csv", comment="#")
    df = pd.read_csv(out)
    assert list(df.columns) == ["time", "current.i_valve", "plant.F_rod", "plant.x_v", "shank.phi"]
    np.testing.assert_allclose(df["current.i_valve"], np.interp(df["time"], data["time"], data["i_valve"]),
                               rtol=1e-11, atol=1e-15)
    assert np.abs(df["plant.F_rod"]).max() > 100.0   # the current drives the cylinder

    past = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "scenarios/replay_valve_current.toml",
                           "-o", str(out), "--quiet", "--stop-time", "2"], cwd=ROOT, capture_output=True, text=True)
    assert past.returncode == 2
    assert "valve_current.csv ends at t = 1 s but the run goes to 2 s; set repeat = true" in past.stderr


# repeated time stamps: steps, as FMPy's input files write them (issue 22, item 8) -------------------------------
STEPS = pd.DataFrame({"time": [0.0, 1.0, 1.0, 2.0, 3.0, 3.0, 4.0], "u": [0.0, 1.0, 5.0, 6.0, 7.0, 0.0, 2.0]})


def _step_reference(t: np.ndarray, interpolation: str) -> np.ndarray:
    """At a repeated time the second row applies, the first is the end of the linear segment before it:
    row i is the last with time <= t; linear goes from row i towards row i + 1 (a later time, by that choice)."""
    times, values = STEPS["time"].to_numpy(), STEPS["u"].to_numpy()
    i = np.searchsorted(times, t, side="right") - 1
    if interpolation == "hold":
        return values[i]
    j = np.minimum(i + 1, len(times) - 1)
    span = np.where(j > i, times[j] - times[i], 1.0)
    return values[i] + (values[j] - values[i]) * (t - times[i]) / span


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
@pytest.mark.parametrize("repeat", [False, True])
def test_a_repeated_time_is_a_step(interpolation: str, repeat: bool) -> None:
    system = System()
    system.add(DataSource("d", STEPS, interpolation=interpolation, repeat=repeat))
    out = simulate(system, start=0.0, stop=8.0 if repeat else 4.0, step=0.25)
    t = out["time"].to_numpy()
    tau = np.mod(t, 4.0) if repeat else t             # the period is 4 s: the last row closes a cycle
    np.testing.assert_allclose(out["d.u"], _step_reference(tau, interpolation), rtol=0, atol=1e-12)
    at = dict(zip(t, out["d.u"]))
    assert at[1.0] == 5.0 and at[3.0] == 0.0                          # the second row from that time on
    assert at[0.75] == (0.0 if interpolation == "hold" else 0.75)     # the first row: the end of the segment
    assert at[2.75] == (6.0 if interpolation == "hold" else 6.75)


def test_a_repeated_time_plays_the_same_from_a_later_start() -> None:
    """_locate (initialisation) agrees with the stepping: a run started on the repeated time begins after the step."""
    system = System()
    system.add(DataSource("d", STEPS, interpolation="linear"))
    out = simulate(system, start=1.0, stop=2.0, step=0.25)
    np.testing.assert_allclose(out["d.u"], _step_reference(out["time"].to_numpy(), "linear"), rtol=0, atol=1e-12)
    assert out["d.u"].iloc[0] == 5.0


@pytest.mark.parametrize("times, repeat, message", [
    ([0.0, 1.0, 1.0, 1.0, 3.0, 3.5, 4.0], False, r"rows 2, 3 and 4 all have time = 1.0; a time may appear twice"),
    ([0.0, 0.0, 1.0, 2.0, 3.0, 3.5, 4.0], False, r"rows 1 and 2 both have the first time = 0.0"),
    ([0.0, 1.0, 1.5, 2.0, 3.0, 4.0, 4.0], True, r"rows 6 and 7 both have the last time = 4.0; with repeat = true"),
])
def test_repeated_times_that_cannot_be_a_step_are_errors(times: list, repeat: bool, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        DataSource("d", STEPS.assign(time=times), repeat=repeat)


def test_three_equal_times_in_a_file_name_the_file_and_rows(tmp_path: Path) -> None:
    (tmp_path / "steps.csv").write_text("time,u\n0,0\n1,1\n1,2\n1,3\n2,4\n")
    with pytest.raises(ConfigError, match=r"data source 'd': .*steps.csv: rows 2, 3 and 4 all have time = 1.0"):
        DataSource("d", tmp_path / "steps.csv")
