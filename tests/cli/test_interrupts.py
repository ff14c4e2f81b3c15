"""Ctrl-C, SIGTERM and --timeout at random moments on every step path of `cosim run`: each run ends with 130, 143 or
124, says so, and leaves a CSV whose rows are exactly a clean run's first rows (nothing skipped, nothing written twice,
every row it reports in the file). Issue 23, defects 1-3c; docs/robustness.md, "Interrupts".

The trials of all paths run at the same time (a few processes at once), with moments drawn from a seeded generator.
"""
from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from paths import ROOT, TESTS

PYCOMPS = (TESTS / "pycomps.py").as_posix()
COSIM = [sys.executable, "-m", "cosim.cli"]
EXPECTED = {"SIGINT": (130, "interrupted"), "SIGTERM": (143, "terminated by SIGTERM"),
            "SIGHUP": (129, "terminated by SIGHUP"), "timeout": (124, "time limit")}


def _fixed(ramp: str, lag: Path, python: bool) -> str:
    """A ramp into two lag FMUs, with a Python lag between them (called back from the kernel) when `python`."""
    middle = (f'[components.m]\nclass = "{PYCOMPS}:ExactLag"\nparameters = {{ T = 0.3 }}\n' if python else
              f'[components.m]\nfmu = "{lag.as_posix()}"\nparameters = {{ T = 0.3 }}\n')
    return f"""connections = [{{ from = "src.y", to = "a.u", gain = 2.0 }}, {{ from = "a.y", to = "m.u", gain = 2.0 }},
               {{ from = "m.y", to = "b.u", gain = 0.5 }}]
[experiment]
stop = 100000.0
step = 0.001
{ramp}
[components.a]
fmu = "{lag.as_posix()}"
parameters = {{ T = 0.5 }}
{middle}
[components.b]
fmu = "{lag.as_posix()}"
parameters = {{ T = 0.2 }}
"""


@pytest.fixture(scope="module")
def scenarios(build_test_fmu, tmp_path_factory) -> dict[str, tuple[Path, list[str]]]:
    """Path name -> (scenario, extra options)."""
    lag, crasher = build_test_fmu("first_order_lag"), build_test_fmu("crasher")
    folder = tmp_path_factory.mktemp("interrupts")
    c_ramp = f'[components.src]\nfmu = "{crasher.as_posix()}"\n'          # y = t, mode 0: never misbehaves
    py_ramp = f'[components.src]\nclass = "{PYCOMPS}:Clock"\n'
    texts = {"c_only": _fixed(c_ramp, lag, python=False), "called_back": _fixed(py_ramp, lag, python=True),
             "step_control": f"""connections = [{{ from = "src.y", to = "p.u", gain = 2.0 }}]
[experiment]
stop = 100000.0
step = 1e-3
[experiment.step_control]
tolerance = 1e-3
min_step = 1e-6
max_step = 1e-3
{c_ramp}
[components.p]
fmu = "{lag.as_posix()}"
parameters = {{ T = 0.05, max_substep = 2e-4 }}
"""}
    for name, text in texts.items():
        (folder / f"{name}.toml").write_text(text)
    return {"kernel": (folder / "c_only.toml", []),
            "kernel_callback": (folder / "called_back.toml", []),
            "compiled": (folder / "called_back.toml", ["--no-native"]),
            "interpreted": (folder / "called_back.toml", ["--debug"]),
            "isolated": (folder / "called_back.toml", ["--isolate-all"]),
            "step_control": (folder / "step_control.toml", [])}


def _lines(csv: Path) -> int:
    try:
        return csv.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def _trial(spawn, scenario: Path, options: list[str], kind: str, moment: float, csv: Path, tmp: Path,
           ready: int = 2, grace: float = 2.0) -> tuple[int, str]:
    """One interrupted run: the signal `moment` s after the CSV has `ready` lines (2: the first chunk of rows is out),
    or --timeout `moment`."""
    env = {**os.environ, "TMPDIR": str(tmp), "COSIM_INTERRUPT_GRACE": str(grace)}
    extra = ["--timeout", f"{moment:.3f}"] if kind == "timeout" else []
    run = spawn([*COSIM, "run", str(scenario), *options, *extra, "-o", str(csv), "--quiet"], cwd=ROOT,
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, env=env,
                start_new_session=True)
    if kind != "timeout":
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and run.poll() is None and _lines(csv) < ready:
            time.sleep(0.01)
        time.sleep(moment)
        os.killpg(run.pid, getattr(signal, kind))     # the whole group, as a terminal does (isolated workers too)
    _, err = run.communicate(timeout=60)
    return run.returncode, err


def test_every_step_path_interrupted_at_random_moments_keeps_a_clean_prefix(scenarios, tmp_path, spawn):
    rng = random.Random(23)
    trials = []
    for path, (scenario, options) in scenarios.items():
        for kind in ("SIGINT", "SIGTERM", "timeout", *(["SIGHUP"] if path == "kernel_callback" else [])):
            moment = rng.uniform(1.0, 2.0) if kind == "timeout" else rng.uniform(0.0, 0.6)
            trials.append((path, scenario, options, kind, moment, tmp_path / f"{path}-{len(trials)}.csv"))
    temp = tmp_path / "tmp"
    temp.mkdir()
    with ThreadPoolExecutor(4) as pool:
        outcomes = list(pool.map(lambda t: _trial(spawn, *t[1:], temp), trials))
    reached: dict[str, float] = {}
    for (path, _, _, kind, moment, csv), (code, err) in zip(trials, outcomes):
        what = f"{path}, {kind} at {moment:.2f} s: {err}"
        assert (code, EXPECTED[kind][1] in err) == (EXPECTED[kind][0], True), what
        for bad in ("Traceback", "Exception ignored", "internal error", "failure"):
            assert bad not in err, what
        if csv.exists():
            lines = csv.read_text().splitlines()
            said = re.search(r"(\d+) rows? computed before the interruption", err)
            assert said and int(said.group(1)) == len(lines) - 1, what
            if len(lines) > 1:
                reached[path] = max(reached.get(path, 0.0), float(lines[-1].split(",")[0]))
        else:
            assert kind == "timeout" and ("while loading" in err or "0 rows computed" in err), what   # not started
    assert not list(temp.iterdir()), "temporary folders left behind"
    assert len(reached) == len(scenarios), f"paths without a row before the interruption: {reached}"
    # the clean runs, just past the furthest interruption; the compiled, interpreted, isolated and called-back paths
    # write the same bytes (tests/master/test_step_equivalence.py), so one run of their scenario is their reference
    for scenario in dict.fromkeys(s for s, _ in scenarios.values()):
        paths = [p for p, (s, _) in scenarios.items() if s == scenario]
        last = max(reached[p] for p in paths)
        clean = tmp_path / f"{scenario.stem}-clean.csv"
        stop = [] if "step_control" in paths else ["--stop-time", f"{last + 0.01:.3f}"]
        if "step_control" in paths:    # the same steps up to where the trials got, without the stop clipping them
            scenario.write_text(scenario.read_text().replace("stop = 100000.0", f"stop = {last + 0.05:.6f}"))
        done = subprocess.run([*COSIM, "run", str(scenario), *stop, "-o", str(clean), "--quiet"],
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        expected = clean.read_text().splitlines()
        for (p, _, _, kind, moment, csv) in trials:
            if p in paths and csv.exists():
                lines = csv.read_text().splitlines()
                assert lines == expected[:len(lines)], f"{p}, {kind} at {moment:.2f} s"


def _lag_chain(folder: Path, lag: Path, substep: float, stop: float) -> Path:
    path = folder / "chain.toml"
    fmu = f'fmu = "{lag.as_posix()}"\nparameters = {{ T = 0.5, max_substep = {substep} }}\n'
    path.write_text(f'connections = ["a.y -> b.u"]\n[experiment]\nstop = {stop}\nstep = 0.01\n'
                    f'[components.a]\n{fmu}[components.b]\n{fmu}')
    return path


def test_the_kernel_takes_the_time_limit_between_two_steps_of_one_long_call(build_test_fmu, tmp_path):
    """Every step in C (two FMUs whose doStep takes about a millisecond), 10,000 steps: one call into the kernel
    would take half a minute or more. --timeout 1.5 stops it between two steps (the kernel returns every 2 ms),
    with every row computed in the CSV and no watchdog needed."""
    scenario = _lag_chain(tmp_path, build_test_fmu("first_order_lag"), 1e-7, 100.0)
    csv = tmp_path / "out.csv"
    done = subprocess.run([*COSIM, "run", str(scenario), "--timeout", "1.5", "-o", str(csv), "--quiet"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 124, done.stderr
    assert "could not stop" not in done.stderr and "native stepping: a, b in C" in done.stderr, done.stderr
    reached = float(re.search(r"at t = ([\d.]+) s \(step (\d+)", done.stderr).group(1))
    lines = csv.read_text().splitlines()
    assert float(lines[-1].split(",")[0]) == pytest.approx(reached)        # the rows of every step taken
    assert len(lines) - 1 == round(reached / 0.01) + 1


@pytest.mark.parametrize("kind, options", [("timeout", []), ("SIGINT", []), ("timeout", ["--no-native"]),
                                           ("SIGINT", ["--debug"])], ids=["kernel", "kernel-sigint", "compiled",
                                                                          "interpreted-sigint"])
def test_an_fmu_call_that_never_returns_is_named_with_the_advice_to_isolate_it(build_test_fmu, tmp_path, spawn, kind,
                                                                              options):
    """The crasher FMU spins forever in doStep from t = 0.5 s, in process: the signal cannot be taken, so the
    watchdog (its grace cut to 0.5 s here) writes the rows, names the call, removes the extracted FMU and ends the
    run (124 / 130)."""
    scenario = tmp_path / "hang.toml"
    crasher = build_test_fmu("crasher").as_posix()
    scenario.write_text(f'[experiment]\nstop = 10.0\nstep = 0.01\n[components.c]\n'
                        f'fmu = "{crasher}"\nparameters = {{ mode = 4, fail_time = 0.5 }}\n')
    csv, temp = tmp_path / "out.csv", tmp_path / "tmp"
    temp.mkdir()
    code, err = _trial(spawn, scenario, options, kind, 1.0, csv, temp, ready=1, grace=0.5)
    assert code == EXPECTED[kind][0], err
    call = "its step" if options else "fmi2DoStep"      # the interpreted step names the op as the compiled one
    assert f"component 'c' did not return from {call} at t = 0.49 s" in err and "isolate = true" in err, err
    times = [float(line.split(",")[0]) for line in csv.read_text().splitlines()[1:]]
    assert times == pytest.approx([0.01 * k for k in range(50)])
    assert "the 50 rows computed before it are in" in err
    assert not list(temp.iterdir())


def test_the_time_limit_covers_loading_many_fmus(build_test_fmu, tmp_path):
    """300 FMUs to check, extract and load take far longer than --timeout 0.3: the command stops while loading."""
    lag = build_test_fmu("first_order_lag").as_posix()
    scenario = tmp_path / "many.toml"
    scenario.write_text("[experiment]\nstop = 1.0\nstep = 0.01\n"
                        + "".join(f'[components.lag{i}]\nfmu = "{lag}"\n' for i in range(300)))
    temp = tmp_path / "tmp"
    temp.mkdir()
    done = subprocess.run([*COSIM, "run", str(scenario), "--timeout", "0.3", "-o", str(tmp_path / "out.csv")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, env={**os.environ, "TMPDIR": str(temp)})
    assert done.returncode == 124, done.stderr
    assert "time limit of 0.3 s (wall clock) while loading" in done.stderr and "Traceback" not in done.stderr
    assert not list(temp.iterdir())
