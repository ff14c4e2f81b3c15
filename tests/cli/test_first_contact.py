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


def test_step_control_neither_pins_nor_holds_an_fmu_with_a_fixed_internal_step(gain_fixed_step, tmp_path, capsys):
    """fixedInternalStepSize is no sample time: the FMU takes every controlled step and follows its input (the
    gain's output is its input, the clock's t + h, in every row), and the steps grow past 10 ms."""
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
fmu = "{gain_fixed_step}"
""")
    assert main(["run", str(path), "-o", str(tmp_path / "o.csv"), "--quiet"]) == 0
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
