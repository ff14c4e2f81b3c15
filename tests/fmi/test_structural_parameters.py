"""FMI 3.0 structural parameters: set in configuration mode before initialisation, array sizes follow
them (the state vector of a model-exchange FMU too), and a set the FMU does not allow is refused up front.

The test model (tests/fmus_raw/array_decay) is hand-written C: n decoupled decays x[i]' = -(i + 1) x[i],
x[i](0) = x0, whose number n (UInt64, 1..8, start 2) is a structural parameter that the FMU accepts in
configuration mode only (FMPy sets it in the instantiated state, which this FMU rejects); the
co-simulation step is exact, x[i](t) = x0 exp(-(i + 1) t).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fmi.test_interop_fmi3_arrays import build_raw_fmu

from cosim.cli import main
from paths import TESTS

RAW = TESTS / "fmus_raw" / "array_decay"


@pytest.fixture(scope="module")
def decay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_raw_fmu(RAW, tmp_path_factory.mktemp("array_decay"))


def test_validates_with_fmpy(decay):
    import fmpy
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(decay)) == []
    result = fmpy.simulate_fmu(str(decay), stop_time=1.0, output_interval=0.5)   # n at its start value 2
    np.testing.assert_allclose(result["x"][-1], [math.exp(-1.0), math.exp(-2.0)], rtol=1e-14)


def _run(tmp_path: Path, decay: Path, table: str = "", args: list[str] = (), extra: str = "") -> tuple[int, pd.DataFrame]:
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\n[components.m]\nfmu = "{decay}"\n{table}{extra}')
    csv = tmp_path / "out.csv"
    code = main(["run", str(path), "-o", str(csv), "--quiet", *args])
    return code, pd.read_csv(csv) if code == 0 else pd.DataFrame()


def _exact(t: np.ndarray, n: int) -> np.ndarray:
    return np.exp(-np.outer(t, np.arange(1, n + 1)))


@pytest.mark.parametrize("table", ["", "isolate = true\n"], ids=["in-process", "isolated"])
def test_co_simulation_arrays_follow_the_structural_parameter(tmp_path, decay, table):
    code, df = _run(tmp_path, decay, table, ["--set", "m.n=3"])
    assert code == 0
    assert list(df.columns) == ["time", "m.x[0]", "m.x[1]", "m.x[2]", "m.sum"]
    exact = _exact(df["time"].to_numpy(), 3)
    np.testing.assert_allclose(df[["m.x[0]", "m.x[1]", "m.x[2]"]].to_numpy(), exact, rtol=1e-11)   # the CSV holds 12 significant digits
    np.testing.assert_allclose(df["m.sum"], exact.sum(axis=1), rtol=1e-11)   # the CSV holds 12 significant digits


def test_model_exchange_state_vector_follows_the_structural_parameter(tmp_path, decay):
    table = 'interface = "model-exchange"\nsolver = { method = "DOP853", rtol = 1e-11, atol = 1e-13 }\n'
    code, df = _run(tmp_path, decay, table + "parameters = { n = 5, x0 = 2.0 }\n")
    assert code == 0
    assert [c for c in df.columns if c.startswith("m.x[")] == [f"m.x[{i}]" for i in range(5)]
    exact = 2.0 * _exact(df["time"].to_numpy(), 5)
    np.testing.assert_allclose(df[[f"m.x[{i}]" for i in range(5)]].to_numpy(), exact, rtol=1e-8, atol=1e-12)


def test_mapped_names_follow_the_new_size(tmp_path, decay):
    code, df = _run(tmp_path, decay, 'map = { first = "x[0]" }\nparameters = { n = 4 }\n')
    assert code == 0
    assert list(df.columns) == ["time", "m.first", "m.x[1]", "m.x[2]", "m.x[3]", "m.sum"]
    np.testing.assert_allclose(df["m.x[3]"], np.exp(-4.0 * df["time"]), rtol=1e-11)
    np.testing.assert_allclose(df["m.first"], np.exp(-df["time"]), rtol=1e-11)


@pytest.mark.parametrize("extra,words", [
    ("parameters = { n = 9 }\n", ["structural parameter 'n' = 9 must be a whole number in [1, 8]"]),
    ("parameters = { n = 2.5 }\n", ["m.n is UInt64", "2.5 is not a whole number"]),
    ('[[events]]\ntime = 0.5\nset = { "m.n" = 3 }\n', ["m.n is a fixed structuralParameter",
                                                       "only inputs and tunable parameters"]),
], ids=["above-max", "not-whole", "during-the-run"])
def test_a_set_the_fmu_does_not_allow_is_refused_up_front(tmp_path, capsys, decay, extra, words):
    path = tmp_path / "s.toml"
    path.write_text(f'[experiment]\nstop = 1.0\nstep = 0.1\n[components.m]\nfmu = "{decay}"\n{extra}')
    for command in ("validate", "run"):
        assert main([command, str(path)]) == 2
        err = capsys.readouterr().err
        for word in words:
            assert word in err, (word, err)


def test_setting_it_after_instantiation_is_refused(decay):
    from cosim.core.errors import ConfigError
    from cosim.fmi.cosimulation import FMUComponent

    comp = FMUComponent("m", decay, parameters={"n": 3})
    comp.instantiate()
    try:
        with pytest.raises(ConfigError, match="can only be set before the run"):
            comp.set({"n": 4})
    finally:
        comp.free()
