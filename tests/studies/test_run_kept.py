"""run_kept: a scenario run on the system a process keeps (reset, parameters applied) gives the rows and CSV bytes of
a run built afresh (load_scenario with overrides, run_scenario), and builds the system once."""
from __future__ import annotations

import pytest

from cosim.core.errors import ConfigError
from cosim.formats.load import load_scenario
from cosim.master.simulation import run_scenario
from cosim.studies.sweep import clear_cache, worker_stats
from cosim.studies.worker import run_kept
from paths import ROOT

SCENARIO = ROOT / "scenarios" / "paper_smc_2hz.toml"


def test_kept_runs_equal_fresh_runs_byte_for_byte(tmp_path):
    clear_cache()
    try:
        builds = worker_stats()["builds"]
        for k, c in enumerate([3000.0, 800.0, 3000.0]):       # the first again after another: reset, not leftovers
            params = {"controller.c": c, **({"plant.K_q": 18.2e-3 * 1.2} if k == 1 else {})}
            fresh = run_scenario(load_scenario(SCENARIO, overrides=params, stop_time=0.2), csv=tmp_path / "fresh.csv")
            kept = run_kept(SCENARIO, params, stop_time=0.2, csv=tmp_path / "kept.csv")
            assert list(kept.columns) == list(fresh.columns)
            assert (kept.to_numpy() == fresh.to_numpy()).all()
            assert (tmp_path / "kept.csv").read_bytes() == (tmp_path / "fresh.csv").read_bytes()
        assert worker_stats()["builds"] - builds == 1
    finally:
        clear_cache()


def test_kept_run_of_an_unknown_parameter_names_it():
    clear_cache()
    try:
        with pytest.raises(ConfigError, match="contrller"):
            run_kept(SCENARIO, {"contrller.c": 1.0}, stop_time=0.01)
    finally:
        clear_cache()
