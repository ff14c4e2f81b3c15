"""A million steps through the CLI: the CSV is complete and memory stays flat (rows stream to disk)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
from paths import TESTS


SCENARIO = """
connections = ["src.y -> int.u"]
[experiment]
stop = {stop}
step = 1e-3
[components.src]
class = "pycomps:Constant"
[components.int]
class = "pycomps:Integrator"
[output]
variables = ["int.y"]
"""

# Runs the CLI in a fresh interpreter and prints its peak resident memory (kB) from /proc.
RUN = """
import sys
from cosim.cli import main
code = main(["run", sys.argv[1], "-o", sys.argv[2], "--quiet"])
peak = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
print("PEAK", peak)
sys.exit(code)
"""


def peak_kb(tmp_path: Path, stop: float) -> tuple[int, Path]:
    scenario = tmp_path / f"run_{stop:g}.toml"
    scenario.write_text(SCENARIO.format(stop=stop))
    csv = tmp_path / f"run_{stop:g}.csv"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", RUN, str(scenario), str(csv)], capture_output=True, text=True,
                         env=env, check=True).stdout
    return int(out.split("PEAK")[1].split()[0]), csv


def test_a_million_steps_keep_memory_flat_and_the_csv_complete(tmp_path):
    if not Path("/proc/self/status").exists():
        import pytest
        pytest.skip("needs /proc to read the peak memory")
    short_peak, _ = peak_kb(tmp_path, 10.0)
    long_peak, csv = peak_kb(tmp_path, 1000.0)
    assert long_peak - short_peak < 16 * 1024, (short_peak, long_peak)
    df = pd.read_csv(csv)
    assert len(df) == 1_000_001
    assert df["time"].iloc[-1] == 1000.0
    assert abs(df["int.y"].iloc[-1] - 1000.0) < 1e-6
    assert df["time"].diff().iloc[1:].between(0.999e-3, 1.001e-3).all()
