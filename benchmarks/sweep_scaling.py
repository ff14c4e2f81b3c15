"""Sweep throughput: runs per second on 1 and 2 workers, the speed-up, and the per-run overhead of the sweep
machinery against running the scenario in-process with run_scenario (load, build, instantiate, run, free), each
in the native kernel and on the Python step ([experiment] native = false). The scenario runs as shipped: its
compiled components (in the kernel, the whole loop in C).

    python benchmarks/sweep_scaling.py [--runs 8] [--stop-time 50] [--short-runs 40]

Long runs (about a second each) measure the parallel speed-up; short runs (50 steps) measure the fixed cost
per run, where reusing the instantiated system pays: "reset" keeps every component (FMUs and compiled components
instantiated once per worker, Component.reset before each run), "built afresh" (Sweep(reuse=False)) loads,
builds and instantiates the system for every run. "cold" includes starting the worker processes (spawn,
imports, first build); "warm" reuses the processes and their built systems from the cold pass (best of two).
The machine's parallel capacity is measured before and after: on a shared machine other jobs cap the speed-up.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from cosim.master.simulation import run_scenario
from cosim.formats.load import load_scenario
from cosim.studies.sweep import Sweep, clear_cache, run_sweep, shutdown_workers

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_smc_2hz.toml"
METRICS = {"e_rms": "rms(sensor.F_L_sample - reference.F_d)", "e_max": "max(abs(sensor.F_L_sample - reference.F_d))"}


def sweep(runs: int, stop_time: float, scenario: Path = SCENARIO, reuse: bool = True) -> Sweep:
    gains = [2000.0 + 2000.0 * i / max(1, runs - 1) for i in range(runs)]
    return Sweep(scenario, grid={"controller.c": gains}, metrics=METRICS, stop_time=stop_time, reuse=reuse)


def python_step_scenario(folder: Path) -> Path:
    """A copy of SCENARIO in `folder` with [experiment] native = false (its ../ paths made absolute)."""
    text = SCENARIO.read_text().replace('"../', f'"{ROOT.as_posix()}/')
    if "[experiment]\n" not in text:
        raise SystemExit(f"{SCENARIO}: no [experiment] table to add native = false to")
    path = folder / SCENARIO.name
    path.write_text(text.replace("[experiment]\n", "[experiment]\nnative = false\n", 1))
    return path


def direct(sw: Sweep) -> float:
    """Each case as a user would run it by hand: load, build, run and free the scenario in this process
    (with BLAS limited to one thread, as the sweep's runs are)."""
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    with threadpool_limits(1):
        for case in sw.design():
            sc = load_scenario(sw.scenario, overrides=case, stop_time=sw.stop_time)
            run_scenario(sc, csv=False)
    return time.perf_counter() - t0


def timed(sw: Sweep, **kw) -> float:
    t0 = time.perf_counter()
    summary = run_sweep(sw, **kw)
    elapsed = time.perf_counter() - t0
    bad = summary[summary["status"] != "ok"]
    if len(bad):
        raise SystemExit(f"benchmark runs failed: {bad['error'].iloc[0]}")
    return elapsed


def _spin(n: int = 6_000_000) -> float:
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i
    return time.perf_counter() - t0


def parallel_capacity() -> float:
    """How many cores two processes get right now: 2.0 on an idle two-core machine, about 1.0 when other
    jobs take the rest. The speed-up of two workers cannot exceed it."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_spin, [10_000, 10_000])
        one = min(pool.apply(_spin) for _ in range(2))
        two = max(pool.map(_spin, [6_000_000, 6_000_000]))
    return 2.0 * one / two


def measure(runs: int, stop_time: float, python_step: Path) -> list[tuple[str, str, float, int]]:
    label = f"{runs} runs x {stop_time:g} s"
    rows = []
    for step, scenario in (("native", SCENARIO), ("Python step", python_step)):
        sw = sweep(runs, stop_time, scenario)
        n = len(sw.design())
        direct(sweep(2, stop_time, scenario))   # warm the imports and the FMU build cache of this process
        rows.append((label, step, "in-process run_scenario (reference)", direct(sw), n))
        clear_cache()
        rows.append((label, step, "sweep, 1 worker (this process), reset", timed(sw, workers=1), n))
        rows.append((label, step, "sweep, 1 worker, built afresh per run",
                     timed(sweep(runs, stop_time, scenario, reuse=False), workers=1), n))
        shutdown_workers()
        rows.append((label, step, "sweep, 2 worker processes, cold", timed(sw, workers=2), n))
        rows.append((label, step, "sweep, 2 worker processes, warm", min(timed(sw, workers=2) for _ in range(2)),
                     n))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=8, help="long runs per measurement")
    p.add_argument("--stop-time", type=float, default=50.0, help="simulated seconds per long run")
    p.add_argument("--short-runs", type=int, default=40)
    args = p.parse_args()
    capacity = parallel_capacity()
    print(f"{SCENARIO.name}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, "
          f"parallel capacity for two processes {capacity:.2f} (2.00 = two idle cores)")
    with tempfile.TemporaryDirectory() as folder:
        python_step = python_step_scenario(Path(folder))
        rows = measure(args.runs, args.stop_time, python_step)
        rows += measure(args.short_runs, 0.05, python_step)
        shutdown_workers()
    capacity = parallel_capacity()
    print(f"after: load average {os.getloadavg()[0]:.2f}, parallel capacity {capacity:.2f} "
          "(other jobs on the machine limit the speed-up to it)")
    print()
    head = ("runs", "step", "mode", "wall s", "runs/s", "s/run", "speed-up", "overhead/run", "native gain")
    print(f"{head[0]:<18} {head[1]:<12} {head[2]:<36} {head[3]:>7} {head[4]:>7} {head[5]:>7} {head[6]:>8} "
          f"{head[7]:>12} {head[8]:>11}")
    base: dict[tuple[str, str], float] = {}
    ref: dict[tuple[str, str], float] = {}
    native: dict[tuple[str, str], float] = {}
    for label, step, mode, wall, n in rows:
        if mode.startswith("in-process"):
            ref[label, step] = wall / n
        if mode.startswith("sweep, 1 worker (this process)"):
            base[label, step] = wall
        if step == "native":
            native[label, mode] = wall
        speed = f"{base[label, step] / wall:.2f}" if (label, step) in base and not mode.startswith("in-") else ""
        over = f"{(wall / n - ref[label, step]) * 1e3:+.1f} ms" if not mode.startswith("in-process") else ""
        gain = f"{wall / native[label, mode]:.2f}" if step != "native" else ""
        print(f"{label:<18} {step:<12} {mode:<36} {wall:7.2f} {n / wall:7.2f} {wall / n:7.3f} {speed:>8} "
              f"{over:>12} {gain:>11}")
    print("\nspeed-up: against the sweep on 1 worker; overhead/run: wall time per run minus the in-process "
          "reference's (negative: reusing instances saves more than the sweep costs; for several workers it is "
          "per run of the whole sweep, so it includes the parallel gain); native gain: the Python step's wall time over "
          "the native kernel's for the same mode")


if __name__ == "__main__":
    main()
