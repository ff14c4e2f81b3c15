"""`cosim run` and `cosim validate` with [experiment.step_control] and --real-time, on the linear feedback pair of
tests/fmus/first_order_lag (the numbers against scipy.linalg.expm are in tests/master/test_step_control_linear.py)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from patched_fmus import patch_model_description

COSIM = str(Path(sys.executable).parent / "cosim")


def cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([COSIM, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)


def scenario(tmp_path: Path, fmu: Path, control: str, extra: str = "", q_fmu: Path | None = None) -> Path:
    path = tmp_path / "pair.toml"
    path.write_text(f"""
connections = [{{ from = "q.y", to = "p.u", gain = -1.0 }}, "p.y -> q.u"]

[experiment]
stop = 2.0
step = 1e-3
algorithm = "jacobi"
{extra}
[experiment.step_control]
{control}

[components.p]
fmu = "{fmu}"
parameters = {{ T = 0.05, K = 0.25, y0 = 1.0, max_substep = 2e-4 }}

[components.q]
fmu = "{q_fmu or fmu}"
parameters = {{ T = 2.0, K = 2.0, max_substep = 2e-4 }}

[output]
csv = "pair.csv"
""")
    return path


@pytest.fixture(scope="module")
def fmu(build_test_fmu) -> Path:
    return build_test_fmu("first_order_lag")


def test_run_prints_accepted_rejected_smallest_largest(fmu, tmp_path) -> None:
    path = scenario(tmp_path, fmu, "tolerance = 1e-3\nmin_step = 1e-6\nmax_step = 0.5")
    done = cosim("run", path, "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "jacobi, variable step 1e-06 .. 0.5 s" in done.stdout
    line = next(n for n in done.stdout.splitlines() if "note: step control" in n)
    assert "accepted steps" in line and "rejected" in line and " .. " in line
    accepted = int(line.split(":")[2].split()[0])
    rows = (tmp_path / "pair.csv").read_text().splitlines()
    assert len(rows) == 1 + accepted + 1 and rows[-1].startswith("2,")
    assert "computed before the failure" not in done.stderr
    again = cosim("run", path, "--quiet", "-o", tmp_path / "again.csv", cwd=tmp_path)
    assert again.returncode == 0 and (tmp_path / "again.csv").read_bytes() == (tmp_path / "pair.csv").read_bytes()


def test_validate_names_what_step_control_cannot_use(fmu, tmp_path) -> None:
    stateless = patch_model_description(fmu, tmp_path / "stateless.fmu", lambda d: d.replace(
        b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"'))
    path = scenario(tmp_path, fmu, "tolerance = 1e-3", q_fmu=stateless)
    for command in ("validate", "run"):
        done = cosim(command, path, cwd=tmp_path)
        assert done.returncode == 2, done.stdout
        assert "'q' cannot (canGetAndSetFMUstate is false)" in done.stderr and "step_control" in done.stderr
    ok = cosim("validate", scenario(tmp_path, fmu, "tolerance = 1e-3"), cwd=tmp_path)
    assert ok.returncode == 0 and "step control: method error, tolerance 0.001" in ok.stdout


@pytest.mark.parametrize("table, message", [
    ("tolerance = -1.0", "tolerance must be a positive number"),
    ("methd = 'error'", "unknown key 'methd' (did you mean 'method'?)"),
    ("method = 'energy'", "method = 'energy' needs bonds"),
    ("min_step = 0.1\nmax_step = 0.01", "min_step (0.1 s) must not exceed max_step (0.01 s)"),
    ("method = 'energy'\nbonds = [['p.y']]", "bonds[0] must be a pair"),
])
def test_bad_settings_name_the_key(fmu, tmp_path, table: str, message: str) -> None:
    done = cosim("validate", scenario(tmp_path, fmu, table), cwd=tmp_path)
    assert done.returncode == 2
    assert "[experiment.step_control]" in done.stderr and message in done.stderr, done.stderr


def test_real_time_option_and_key(fmu, tmp_path) -> None:
    path = scenario(tmp_path, fmu, "tolerance = 1e-3", extra="real_time = 4.0")
    done = cosim("run", path, "--quiet", "--stop-time", "0.4", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "note: paced at 4x real time" in done.stdout
    done = cosim("run", path, "--quiet", "--stop-time", "0.2", "--real-time", cwd=tmp_path)
    assert "note: paced at real time" in done.stdout
    bad = cosim("run", path, "--real-time", "-2", cwd=tmp_path)
    assert bad.returncode == 2 and "--real-time -2.0: give a positive factor" in bad.stderr


def test_ssp_keeps_step_control_and_real_time(fmu, tmp_path) -> None:
    from cosim.formats.load import load_scenario
    from cosim.formats.ssp_import import export_ssp, load_ssp

    path = scenario(tmp_path, fmu, "tolerance = 1e-3\nmethod = 'energy'\nbonds = [['p.y', 'q.y']]",
                    extra="real_time = 8.0")
    original = load_scenario(path, stop_time=0.2)
    imported = load_ssp(export_ssp(original, tmp_path / "pair.ssp"))
    assert imported.experiment == original.experiment
    assert imported.experiment.step_control.bonds == (("p.y", "q.y"),)
    a = original.execution(csv=False).run()
    b = imported.execution(csv=False).run()
    assert a.to_numpy().tobytes() == b.to_numpy().tobytes()
