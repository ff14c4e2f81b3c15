"""Sweeps a user can leave alone: time limits, fingerprints of what runs depend on, a master killed mid-sweep,
workers that cannot start, an unreachable scheduler, no temporary folder left behind (real `cosim` processes)."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from cosim.studies.sweep import Sweep, WorkerStartError, run_sweep, shutdown_workers, summary_columns_for_comparison
from paths import ROOT, TESTS

DATA = TESTS / "sweep_data"
HANG = DATA / "hang.toml"
PYCOMPS = (DATA.parent / "pycomps.py").as_posix()


@pytest.fixture(scope="module", autouse=True)
def _stop_worker_pools():
    yield
    shutdown_workers()


def cosim(*args: str, cwd: Path = ROOT, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})})


# time limits ---------------------------------------------------------------------------------------------
def test_a_run_that_never_returns_is_stopped_at_its_limit_and_the_sweep_goes_on():
    sw = Sweep(HANG, grid={"h.hang": [0, 1, 2, 0], "h.gain": [3.0]}, metrics={"y": "last(h.y)"}, timeout=1.0)
    t0 = time.perf_counter()
    summary = run_sweep(sw, workers=1)
    took = time.perf_counter() - t0
    assert list(summary["status"]) == ["ok", "timeout", "timeout", "ok"]
    assert summary["y"].iloc[0] == pytest.approx(0.3) and summary["y"].iloc[3] == pytest.approx(0.3)
    python_hang, native_like = summary["error"].iloc[1], summary["error"].iloc[2]
    assert "time limit of 1 s" in python_hang and "at t = 0.05 s (step 5 of 10)" in python_hang
    assert "time limit of 1 s" in native_like and "worker process was stopped" in native_like
    assert took < 60.0       # two limits of 1 s, a grace of 2 s, worker restarts; not forever


def test_a_run_that_crashes_its_worker_under_a_time_limit_is_failed_once_not_retried_forever():
    sw = Sweep(DATA / "crashy.toml", grid={"c.crash": [0, 1, 0], "c.gain": [2.0]}, metrics={"y": "last(c.y)"},
               timeout=30.0)
    summary = run_sweep(sw, workers=2)
    assert list(summary["status"]) == ["ok", "failed", "ok"]
    assert "worker process died" in summary["error"].iloc[1]
    assert summary["y"].iloc[0] == pytest.approx(0.2)


def test_timeout_from_the_command_line_overrides_the_sweep_file_and_is_reported(tmp_path):
    sweep = tmp_path / "hang_sweep.toml"
    sweep.write_text(f'scenario = "{HANG.as_posix()}"\ntimeout = 600.0\n[grid]\n"h.hang" = [0, 1]\n'
                     '[metrics]\ny = "last(h.y)"\n')
    done = cosim("sweep", str(sweep), "-o", str(tmp_path / "out"), "--workers", "1", "--timeout", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    assert "case 1 timeout: the run reached its time limit of 1 s" in done.stdout
    summary = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert list(summary["status"]) == ["ok", "timeout"]
    bad = cosim("sweep", str(sweep), "-o", str(tmp_path / "out"), "--timeout", "-1")
    assert bad.returncode == 2 and "--timeout must be a positive number" in bad.stderr


def test_cosim_run_timeout_keeps_the_rows_and_exits_124(tmp_path):
    csv = tmp_path / "hang.csv"
    t0 = time.perf_counter()
    done = cosim("run", str(HANG), "--set", "h.hang=1", "--set", "h.gain=2", "--timeout", "1", "-o", str(csv),
                 "--quiet")
    assert done.returncode == 124, done.stderr
    assert time.perf_counter() - t0 < 30.0
    assert "time limit of 1 s (wall clock) at t = 0.05 s" in done.stderr and "Traceback" not in done.stderr
    rows = pd.read_csv(csv)
    assert list(rows["time"]) == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])
    assert list(rows["h.y"]) == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.08, 0.10])
    fine = cosim("run", str(HANG), "--timeout", "30", "-o", str(csv), "--quiet")
    assert fine.returncode == 0 and len(pd.read_csv(csv)) == 11


# fingerprints --------------------------------------------------------------------------------------------
def _scenario_with_config(folder: Path, T: float) -> Path:
    (folder / "lag_config.toml").write_text(f'class = "{PYCOMPS}:ExactLag"\nparameters = {{ T = {T}, K = 1.0 }}\n')
    scenario = folder / "lag.toml"
    scenario.write_text(textwrap.dedent(f"""\
        connections = ["src.y -> lag.u"]
        [experiment]
        start = 0.0
        stop = 1.0
        step = 0.01
        [components.src]
        class = "{PYCOMPS}:Constant"
        parameters = {{ value = 2.0 }}
        [components.lag]
        config = "lag_config.toml"
        [output]
        variables = ["lag.y"]
        """))
    return scenario


def _journal(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "runs.jsonl").read_text().splitlines()]


def test_editing_a_component_config_reruns_exactly_the_stale_runs(tmp_path, capsys):
    scenario = _scenario_with_config(tmp_path, 0.25)
    out = tmp_path / "out"
    full = Sweep(scenario, grid={"lag.K": [1.0, 2.0, 3.0]}, metrics={"y_end": "last(lag.y)"})
    first = run_sweep(full, out_dir=out)
    assert len(_journal(out)) == 3 and first["fingerprint"].str.len().eq(16).all()
    _scenario_with_config(tmp_path, 0.5)                       # the config changes, the scenario file does not
    run_sweep(Sweep(scenario, grid={"lag.K": [1.0]}, metrics={"y_end": "last(lag.y)"}), out_dir=out)
    assert "1 finished run is stale" in capsys.readouterr().err
    assert len(_journal(out)) == 4
    resumed = run_sweep(full, out_dir=out)
    assert "2 finished runs are stale" in capsys.readouterr().err
    assert len(_journal(out)) == 6 and resumed.attrs["stale"] == 2      # K = 1 was already up to date
    fresh = run_sweep(full, out_dir=tmp_path / "fresh")
    pd.testing.assert_frame_equal(summary_columns_for_comparison(resumed), summary_columns_for_comparison(fresh))
    assert resumed["y_end"].iloc[2] == pytest.approx(3.0 * 2.0 * (1 - math.exp(-1 / 0.5)), rel=1e-12)
    assert (resumed["fingerprint"] != first["fingerprint"]).all()
    on_disk = pd.read_csv(out / "summary.csv", dtype={"fingerprint": str})
    assert list(on_disk["fingerprint"]) == list(resumed["fingerprint"])
    again = run_sweep(full, out_dir=out)                       # nothing changed: nothing runs
    assert len(_journal(out)) == 6 and again.attrs["stale"] == 0


def test_keep_stale_accepts_old_runs_and_editing_a_component_source_makes_them_stale(tmp_path, capsys):
    comp = tmp_path / "mycomp.py"
    comp.write_text(Path(PYCOMPS).read_text())
    scenario = tmp_path / "lag.toml"
    scenario.write_text('[experiment]\nstart = 0.0\nstop = 0.1\nstep = 0.01\n[components.src]\n'
                        'class = "mycomp.py:Constant"\nparameters = { value = 2.0 }\n')
    sw = Sweep(scenario, grid={"src.value": [1.0, 2.0]}, metrics={"y": "last(src.y)"})
    first = run_sweep(sw, out_dir=tmp_path / "out")
    comp.write_text(comp.read_text() + "\n# an edit\n")
    kept = run_sweep(sw, out_dir=tmp_path / "out", keep_stale=True)
    assert len(_journal(tmp_path / "out")) == 2 and kept.attrs["stale"] == 0
    assert list(kept["fingerprint"]) == list(first["fingerprint"])            # the old runs, as they were
    rerun = run_sweep(sw, out_dir=tmp_path / "out")
    assert len(_journal(tmp_path / "out")) == 4 and rerun.attrs["stale"] == 2
    assert "2 finished runs are stale" in capsys.readouterr().err


def test_a_component_module_edited_in_the_same_session_reruns_with_the_new_code(tmp_path, monkeypatch, capsys):
    package = tmp_path / "edited_components_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    source = Path(PYCOMPS).read_text()
    (package / "consts.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    scenario = tmp_path / "c.toml"
    scenario.write_text('[experiment]\nstart = 0.0\nstop = 0.1\nstep = 0.01\n[components.src]\n'
                        'class = "edited_components_pkg.consts:Constant"\n')
    sw = Sweep(scenario, grid={"src.value": [1.0, 2.0]}, metrics={"y": "last(src.y)"})
    assert list(run_sweep(sw, out_dir=tmp_path / "out")["y"]) == [1.0, 2.0]
    edited = source.replace("    def do_step(self, t: float, h: float) -> None:\n        self.y = self.value",
                            "    def do_step(self, t: float, h: float) -> None:\n        self.y = 10.0 * self.value")
    assert edited != source
    (package / "consts.py").write_text(edited)
    again = run_sweep(sw, out_dir=tmp_path / "out")
    assert again.attrs["stale"] == 2 and list(again["y"]) == [10.0, 20.0]


# a master killed mid-sweep -------------------------------------------------------------------------------
def test_a_master_killed_mid_sweep_resumes_to_the_summary_of_an_uninterrupted_sweep(tmp_path, spawn):
    sweep = tmp_path / "slow.toml"
    sweep.write_text(textwrap.dedent(f"""\
        scenario = "{(DATA / 'lag.toml').as_posix()}"
        stop_time = 4.0
        [grid]
        "lag.K" = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0]
        [metrics]
        y_end = "last(lag.y)"
        y_rms = "rms(lag.y)"
        """))
    out = tmp_path / "out"
    master = spawn([sys.executable, "-m", "cosim.cli", "sweep", str(sweep), "-o", str(out), "--workers",
                    "1", "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = out / "runs.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and master.poll() is None:
        if journal.exists() and journal.read_text().count("\n") >= 3:
            break
        time.sleep(0.005)
    master.send_signal(signal.SIGKILL)
    master.wait()
    before = journal.read_text().count("\n")
    assert 3 <= before < 12, "the sweep finished before it could be killed"
    with open(journal, "a") as f:
        f.write('{"case": 5, "run_id": "cut')                 # as a record cut short by the kill would look
    resumed = cosim("sweep", str(sweep), "-o", str(out), "--workers", "1", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    records = [json.loads(line) for line in journal.read_text().splitlines()]
    assert len(records) == 12 and len({r["run_id"] for r in records}) == 12      # nothing lost, nothing twice
    whole = cosim("sweep", str(sweep), "-o", str(tmp_path / "whole"), "--workers", "1", "--quiet")
    assert whole.returncode == 0
    a = summary_columns_for_comparison(pd.read_csv(out / "summary.csv", keep_default_na=False))
    b = summary_columns_for_comparison(pd.read_csv(tmp_path / "whole" / "summary.csv", keep_default_na=False))
    pd.testing.assert_frame_equal(a, b)
    assert not list(out.glob("*.tmp"))


@pytest.mark.parametrize("hang", [1, 2], ids=["python-loop", "c-call-holding-the-gil"])
def test_workers_of_a_killed_master_stop_even_in_a_run_that_never_returns(tmp_path, spawn, hang):
    """hang = 2: the run is stuck in C holding the GIL, where the worker's watching thread cannot run; on Linux the
    kernel kills it when its master dies (PR_SET_PDEATHSIG)."""
    sweep = tmp_path / "stuck.toml"
    sweep.write_text(f'scenario = "{HANG.as_posix()}"\n[grid]\n"h.hang" = [{hang}]\n"h.gain" = [1.0, 2.0]\n'
                     '[metrics]\ny = "last(h.y)"\n')
    temp = tmp_path / "tmp"
    temp.mkdir()
    master = spawn([sys.executable, "-m", "cosim.cli", "sweep", str(sweep), "-o", str(tmp_path / "out"),
                    "--workers", "2", "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env={**os.environ, "TMPDIR": str(temp)})
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(workers) < 2:     # each worker announces its run in the marker folder
        time.sleep(0.2)
        workers = [int(p.name) for p in temp.glob("cosim-sweep-*/*") if p.name.isdigit()]
    try:
        assert len(workers) == 2
        time.sleep(1.0)                            # both are stuck in their first run now (t = 0.05 s)
        master.send_signal(signal.SIGKILL)
        master.wait()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
            time.sleep(0.2)
        assert not any(_alive(pid) for pid in workers), [(p, _state(p), _parent(Path(f"/proc/{p}"))) for p in workers]
    finally:
        master.kill()
        master.wait()
        for pid in filter(_alive, workers):     # what this test started ends with it, whatever it found
            os.kill(pid, signal.SIGKILL)


def _alive(pid: int) -> bool:
    return Path(f"/proc/{pid}").exists() and _state(pid) != "Z"


def _parent(proc: Path) -> int:
    try:
        return int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "gone"


def _cmdline(proc: Path) -> bytes:
    try:
        return (proc / "cmdline").read_bytes()
    except OSError:
        return b""


# workers that cannot start, unreachable scheduler, temporary folders -------------------------------------
def test_a_script_without_main_guard_fails_fast_and_leaves_no_temp_folder(tmp_path):
    script = tmp_path / "no_guard.py"
    script.write_text(textwrap.dedent(f"""\
        from cosim.studies.sweep import Sweep, run_sweep
        sw = Sweep("{(DATA / 'lag.toml').as_posix()}", grid={{"lag.K": [1.0, 2.0, 3.0]}},
                   metrics={{"y": "last(lag.y)"}})
        print(run_sweep(sw, workers=2))
        """))
    temp = tmp_path / "tmp"
    temp.mkdir()
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "TMPDIR": str(temp)})
    assert time.perf_counter() - t0 < 90
    assert done.returncode != 0
    assert WorkerStartError.__name__ in done.stderr and 'if __name__ == "__main__":' in done.stderr
    assert list(temp.iterdir()) == []


def test_every_sweep_leaves_no_cosim_sweep_temp_folder(tmp_path):
    temp = tmp_path / "tmp"
    temp.mkdir()
    for workers in ("1", "2"):
        done = cosim("sweep", str(DATA / "lag_sweep.toml"), "-o", str(tmp_path / f"out{workers}"), "--workers",
                     workers, "--quiet", env={"TMPDIR": str(temp)})
        assert done.returncode == 0, done.stderr
    assert list(temp.glob("cosim-sweep-*")) == []


def test_an_unreachable_scheduler_is_one_line_and_exit_2_at_once(tmp_path):
    t0 = time.perf_counter()
    done = cosim("sweep", str(DATA / "lag_sweep.toml"), "-o", str(tmp_path / "out"), "--scheduler",
                 "tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 20.0
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "tcp://127.0.0.1:9" in lines[0] and "unreachable" in lines[0]
    assert not (tmp_path / "out").exists()


# what must keep working: Ctrl-C --------------------------------------------------------------------------
def test_ctrl_c_on_a_run_exits_130_and_keeps_every_row(tmp_path, spawn):
    csv = tmp_path / "hang.csv"
    run = spawn([sys.executable, "-m", "cosim.cli", "run", str(HANG), "--set", "h.hang=1", "-o", str(csv),
                 "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)                       # imports, then spinning at t = 0.05 s for good
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert "interrupted" in err and "6 rows computed before the interruption" in err
    assert list(pd.read_csv(csv)["time"]) == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_on_a_sweep_writes_the_summary_so_far_and_it_resumes(tmp_path, spawn, sig):
    """Ctrl-C, or SIGTERM (kill, a CI time-out): exit 130 / 143, the summary so far, no cosim-sweep-* folder left."""
    sweep = tmp_path / "stuck.toml"
    sweep.write_text(f'scenario = "{HANG.as_posix()}"\n[grid]\n"h.hang" = [0, 1]\n"h.gain" = [1.0, 2.0, 3.0, 4.0]\n'
                     '[metrics]\ny = "last(h.y)"\n')
    out = tmp_path / "out"
    temp = tmp_path / "tmp"
    temp.mkdir()
    master = spawn([sys.executable, "-m", "cosim.cli", "sweep", str(sweep), "-o", str(out), "--workers",
                    "1", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                   env={**os.environ, "TMPDIR": str(temp)})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not ((out / "runs.jsonl").exists()
                                               and (out / "runs.jsonl").read_text().count("\n") >= 4):
        time.sleep(0.05)
    time.sleep(0.5)                       # the fifth run (h.hang = 1) spins
    master.send_signal(sig)
    master.communicate(timeout=60)
    assert master.returncode == 128 + sig
    assert not list(temp.glob("cosim-sweep-*"))
    assert list(pd.read_csv(out / "summary.csv")["case"]) == [0, 1, 2, 3]
    done = cosim("sweep", str(sweep), "-o", str(out), "--workers", "1", "--timeout", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["status"]) == ["ok"] * 4 + ["timeout"] * 4
    assert list(summary["y"].iloc[:4]) == pytest.approx([0.1, 0.2, 0.3, 0.4])
    assert len((out / "runs.jsonl").read_text().splitlines()) == 8
