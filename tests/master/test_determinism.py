"""The same scenario and seed give byte-identical CSV: run after run, isolated or not, in sweeps on 1 or 2 workers."""
from __future__ import annotations

import tempfile
from pathlib import Path

import pandas as pd
import pytest

from cosim.cli import main
from paths import ROOT

SCENARIO = """
connections = [{{ from = "lag.y", to = "sensor.F_rod", gain = 100.0 }}]

[experiment]
stop = 0.5
step = 1e-3

[components.lag]
fmu = "{lag}"
parameters = {{ T = 0.1, u = 1.0, K = 2.0 }}
{isolate}
[components.sensor]
class = "components.sensor:ForceSensor"
parameters = {{ noise_std = 3.0, adc_bits = 16, velocity_noise_std = 5e-4, seed = {seed} }}
"""


def write(tmp_path: Path, lag: Path, seed: int = 7, isolate: bool = False, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(SCENARIO.format(lag=lag.as_posix(), seed=seed, isolate="isolate = true" if isolate else ""))
    return path


def run(scenario: Path, csv: Path) -> bytes:
    assert main(["run", str(scenario), "-o", str(csv), "--quiet"]) == 0
    return csv.read_bytes()


def test_repeated_runs_are_byte_identical_and_the_seed_matters(build_test_fmu, tmp_path):
    lag = build_test_fmu("first_order_lag")
    scenario = write(tmp_path, lag)
    first = run(scenario, tmp_path / "a.csv")
    assert first == run(scenario, tmp_path / "b.csv")
    assert first == run(write(tmp_path, lag, isolate=True, name="iso.toml"), tmp_path / "iso.csv")
    other = run(write(tmp_path, lag, seed=8, name="other.toml"), tmp_path / "c.csv")
    assert other != first
    a, c = pd.read_csv(tmp_path / "a.csv"), pd.read_csv(tmp_path / "c.csv")
    assert (a["lag.y"] == c["lag.y"]).all() and (a["sensor.F_meas"] != c["sensor.F_meas"]).any()


SWEEP = """
scenario = "s.toml"
per_run_csv = "all"

[grid]
"lag.T" = [0.05, 0.1]

[random]
samples = 2
seed = 3
[random.parameters]
"sensor.seed" = { distribution = "integers", low = 0, high = 1000000 }

[metrics]
f_max = "max(abs(sensor.F_meas))"
"""


@pytest.mark.skipif(not ROOT.joinpath("cosim", "studies", "sweep.py").exists(),
                    reason="cosim.studies.sweep not present")
def test_sweeps_on_one_and_two_workers_give_identical_bytes(build_test_fmu, tmp_path, monkeypatch):
    """Also: once the workers are shut down and the caches cleared, no extracted FMU folder is left."""
    from cosim.studies.sweep import clear_cache, run_sweep, shutdown_workers

    write(tmp_path, build_test_fmu("first_order_lag"))
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)
    private = tmp_path / "tmp"
    private.mkdir()
    shutdown_workers()
    monkeypatch.setenv("TMPDIR", str(private))
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    try:
        summaries = {w: run_sweep(sweep, out_dir=tmp_path / f"w{w}", workers=w) for w in (1, 2)}
    finally:
        shutdown_workers()
        clear_cache()
    assert list(private.iterdir()) == []
    one, two = summaries[1], summaries[2]
    assert len(one) == 4 and (one["status"] == "ok").all() and (two["status"] == "ok").all()
    columns = [c for c in one.columns if c not in ("wall_time", "worker", "csv")]
    pd.testing.assert_frame_equal(one[columns], two[columns])
    for a, b in zip(one["csv"], two["csv"]):
        pa, pb = Path(tmp_path / "w1", a), Path(tmp_path / "w2", b)
        assert pa.read_bytes() == pb.read_bytes()
    assert one["f_max"].nunique() == 4
