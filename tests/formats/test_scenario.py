"""Scenario files, component configs, the CLI, and every bad-input case with its message."""
from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.core.errors import CosimError
from cosim.master.simulation import run_scenario
from cosim.formats.load import load_scenario

LOOP = """
connections = ["src.y -> lag.u"]

[experiment]
start = 0.0
stop = 1.0
step = 1e-3
algorithm = "gauss-seidel"

[components.src]
class = "pycomps:Constant"
parameters = { value = 2.0 }

[components.lag]
config = "lag.toml"
parameters = { T = 0.25 }

[output]
csv = "out/run.csv"
variables = ["lag.*", "src.y"]
"""

LAG_CONFIG = """
class = "pycomps:ExactLag"
parameters = { T = 99.0, K = 3.0 }
"""


@pytest.fixture
def scenario(tmp_path):
    (tmp_path / "lag.toml").write_text(LAG_CONFIG)
    path = tmp_path / "loop.toml"
    path.write_text(LOOP)
    return path


def test_scenario_runs_with_config_merge_and_relative_paths(scenario):
    sc = load_scenario(scenario)
    assert sc.components["lag"].parameters == {"T": 0.25, "K": 3.0}
    df = run_scenario(sc, csv=True)
    t = df["time"].to_numpy()
    np.testing.assert_allclose(df["lag.y"], 6.0 * (1 - np.exp(-t / 0.25)), atol=1e-12)
    on_disk = pd.read_csv(scenario.parent / "out" / "run.csv")
    assert list(on_disk.columns) == ["time", "lag.y", "src.y"]
    np.testing.assert_allclose(on_disk.to_numpy(), df.to_numpy(), rtol=1e-11)


def test_overrides_and_stop_time(scenario):
    df = run_scenario(load_scenario(scenario, overrides={"src.value": 1.0}, stop_time=0.5), csv=False)
    assert df["time"].iloc[-1] == 0.5
    assert df["lag.y"].iloc[-1] == pytest.approx(3.0 * (1 - np.exp(-2.0)), abs=1e-12)


def test_same_scenario_gives_byte_identical_csv(scenario, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["run", str(scenario), "-o", str(a), "--quiet"]) == 0
    assert main(["run", str(scenario), "-o", str(b), "--quiet"]) == 0
    assert a.read_bytes() == b.read_bytes()


def test_cli_run_validate_plot(scenario, tmp_path, capsys):
    out = tmp_path / "cli.csv"
    assert main(["run", str(scenario), "-o", str(out), "--quiet", "--set", "lag.T=0.5", "--stop-time", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "200 steps" in text and str(out) in text
    assert pd.read_csv(out)["time"].iloc[-1] == pytest.approx(0.2)
    assert main(["validate", str(scenario)]) == 0
    assert "stepping order: src -> lag" in capsys.readouterr().out
    png = tmp_path / "fig.png"
    assert main(["plot", str(out), "lag.*", "-o", str(png)]) == 0
    assert png.stat().st_size > 1000


def test_cli_failure_exit_code_keeps_rows(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent("""
        [experiment]
        stop = 1.0
        step = 0.01
        [components.bad]
        class = "pycomps:Faulty"
        parameters = { fail_time = 0.3 }
        """))
    out = tmp_path / "bad.csv"
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "component 'bad' raised RuntimeError" in err and "t = 0.3 s" in err and "Traceback" not in err
    assert len(pd.read_csv(out)) == 31


BASE = {
    "experiment": "[experiment]\nstop = 1.0\nstep = 0.01\n",
    "src": '[components.src]\nclass = "pycomps:Constant"\n',
    "lag": '[components.lag]\nclass = "pycomps:ExactLag"\n',
}

# (scenario text, words the message must contain) -- one row per way a user can get it wrong
BAD_INPUT = [
    ('connections = ["src.y -> lga.u"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["unknown component 'lga'", "did you mean 'lag'"]),
    ('connections = ["src.y -> lag.uu"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["no variable 'uu'", "did you mean 'u'"]),
    ('connections = ["lag.u -> src.y"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["lag.u is 'input', not an output"]),
    ('connections = ["src.y -> lag.T"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["lag.T is 'parameter', not an input"]),
    ('connections = ["src.y -> lag.u", "lag.y -> lag.u"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["already driven by src.y"]),
    ('connections = ["src.y lag.u"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["must read 'source.output -> target.input'"]),
    ('connections = ["src.y -> lag.y2"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"],
     ["no variable 'y2'"]),
    ('connections = ["clock.y -> lag.u"]\n' + BASE["experiment"] + BASE["lag"] + '[components.clock]\nclass = "pycomps:Clock"\n',
     ["unit mismatch", "clock.y is in 's'", "lag.u in 'V'", "gain"]),
    (BASE["experiment"].replace("step = 0.01", "step = 0.0") + BASE["src"], ["step must be positive"]),
    (BASE["experiment"].replace("step = 0.01", "step = -1.0") + BASE["src"], ["step must be positive"]),
    (BASE["experiment"].replace("stop = 1.0", "stop = 1.005") + BASE["src"], ["not a whole multiple of step"]),
    (BASE["experiment"].replace("stop = 1.0", "stop = 0.0") + BASE["src"], ["must be after start"]),
    (BASE["experiment"] + 'algorithm = "gauss-siedel"\n' + BASE["src"], ["did you mean 'gauss-seidel'"]),
    (BASE["experiment"] + "stpe = 1\n" + BASE["src"], ["unknown key 'stpe'", "'step'?"]),
    (BASE["experiment"] + BASE["src"] + "paramters = { value = 1 }\n", ["unknown key 'paramters'", "did you mean 'parameters'"]),
    (BASE["experiment"] + BASE["src"] + "parameters = { valeu = 1 }\n", ["no variable 'valeu'", "did you mean 'value'"]),
    (BASE["experiment"] + BASE["src"] + 'parameters = { value = "high" }\n', ["is Float64", "not a finite number"]),
    (BASE["experiment"] + BASE["src"] + "parameters = { y = 1.0 }\n", ["src.y is an output and cannot be set"]),
    (BASE["experiment"] + '[components.src]\nclass = "pycomps:Constnt"\n', ["no class 'Constnt'", "did you mean 'Constant'"]),
    (BASE["experiment"] + '[components.src]\nclass = "nosuchmodule:X"\n', ["cannot import module 'nosuchmodule'"]),
    (BASE["experiment"] + '[components.src]\nclass = "pycomps.Constant"\n', ["must read 'package.module:ClassName'"]),
    (BASE["experiment"] + '[components.src]\nfmu = "missing.fmu"\n', ["does not exist"]),
    (BASE["experiment"] + '[components.src]\nconfig = "missing.toml"\n', ["file not found", "missing.toml"]),
    (BASE["experiment"] + '[components.src]\nstep_multiplier = 1\n', ["needs 'fmu"]),
    (BASE["experiment"] + BASE["src"] + "step_multiplier = 0\n", ["step_multiplier must be a whole number >= 1"]),
    (BASE["experiment"], ["no [components.NAME] table"]),
    (BASE["experiment"] + BASE["src"] + "[output]\nvariables = ['src.z']\n", ["no variable 'z'"]),
    (BASE["experiment"] + BASE["src"] + "[output]\nvariables = ['scr.*']\n", ["unknown component 'scr'", "did you mean 'src'"]),
    (BASE["experiment"] + BASE["src"] + "[[events]]\ntime = 0.5\nset = { 'src.vale' = 2 }\n", ["no variable 'vale'"]),
    (BASE["experiment"] + BASE["src"] + "[[events]]\ntime = 0.505\nset = { 'src.value' = 2 }\n", ["does not fall on the step grid"]),
    (BASE["experiment"] + BASE["src"] + "[[events]]\ntime = 5.0\nset = { 'src.value' = 2 }\n", ["outside the experiment"]),
    (BASE["experiment"] + BASE["src"] + "[[events]]\ntime = 0.5\nset = { 'src.y' = 2 }\n", ["only inputs and tunable parameters"]),
    ('connections = ["src.y -> lag.u"]\n' + BASE["experiment"] + BASE["src"] + BASE["lag"] + "[[events]]\ntime = 0.5\nset = { 'lag.u' = 2 }\n",
     ["driven by a connection"]),
    (BASE["experiment"] + BASE["src"] + "[[events]]\ntime = 0.5\nramp = { 'src.value' = 2 }\n", ["a ramp needs 'duration'"]),
    (BASE["experiment"] + "order = ['srcc']\n" + BASE["src"], ["unknown component 'srcc'"]),
    ("[experiment\nstop = 1\n", ["TOML syntax error", "line 1"]),
]


@pytest.mark.parametrize("text,needles", BAD_INPUT, ids=[f"case{i}" for i in range(len(BAD_INPUT))])
def test_bad_input_gives_a_clear_message(tmp_path, capsys, text, needles):
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    with pytest.raises(CosimError):
        load_scenario(path).execution(csv=False)
