"""The floor of benchmarks/closed_loop.py, benchmarks/loop_monolith.py (the paper loop as one numba function),
computes what the co-simulation computes: the same plant equations, sub-steps, stepping order and component
steps give the compiled co-simulation's recorded values byte for byte, and the Python components' loop to 1e-9."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from cosim.formats.load import load_scenario
from cosim.master.simulation import run_scenario
from paths import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
from loop_monolith import RECORDED, Monolith, deviation  # noqa: E402


@pytest.mark.parametrize("name", ["paper_smc_2hz", "paper_rbf_10hz"])
def test_the_monolith_is_the_compiled_co_simulation(name):
    assert deviation(name, 0.3) == {col: 0.0 for col in RECORDED}


def test_the_monolith_agrees_with_the_python_components_loop():
    mono = Monolith.from_scenario("paper_rbf_2hz", 0.3).run()
    df = run_scenario(load_scenario(ROOT / "scenarios" / "paper_rbf_2hz.toml", stop_time=0.3, compiled=False),
                      csv=False)
    for j, col in enumerate(RECORDED):
        a = df[col].to_numpy()
        assert np.abs(mono[:, j] - a).max() <= 1e-9 * np.abs(a).max(), col
    assert np.abs(mono[:, 0]).max() > 100.0           # the loop moved: F_L follows the 200 N reference
