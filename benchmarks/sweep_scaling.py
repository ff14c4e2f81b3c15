"""Sweep throughput: runs per second on 1 and 2 workers, the speed-up, and the per-run overhead of the sweep
machinery against running the scenario in-process with run_scenario (load, build, instantiate, run, free).

    python benchmarks/sweep_scaling.py [--runs 8] [--stop-time 50] [--short-runs 40]

Long runs (about a second each) measure the parallel speed-up; short runs (50 steps) measure the fixed cost
per run, where reusing the instantiated system pays. "cold" includes starting the worker processes (spawn,
imports, first build); "warm" reuses the processes and their built systems from the cold pass (best of two).
The machine's parallel capacity is measured before and after: on a shared machine other jobs cap the speed-up.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from cosim.master.simulation import run_scenario
from cosim.formats.load import load_scenario
from cosim.studies.sweep import Sweep, clear_cache, run_sweep, shutdown_workers

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_smc_2hz.toml"
METRICS = {"e_rms": "rms(sensor.F_L_sample - reference.F_d)", "e_max": "max(abs(sensor.F_L_sample - reference.F_d))"}


def sweep(runs: int, stop_time: float) -> Sweep:
    gains = [2000.0 + 2000.0 * i / max(1, runs - 1) for i in range(runs)]
    return Sweep(SCENARIO, grid={"controller.c": gains}, metrics=METRICS, stop_time=stop_time)


def direct(sw: Sweep, native: bool = True) -> float:
    """Each case as a user would run it by hand: load, build, run and free the scenario in this process
    (with BLAS limited to one thread, as the sweep's runs are); `native` = false: the compiled Python step."""
    from dataclasses import replace

    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    with threadpool_limits(1):
        for case in sw.design():
            sc = load_scenario(SCENARIO, overrides=case, stop_time=sw.stop_time)
            sc.experiment = replace(sc.experiment, native=native)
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


def measure(sw: Sweep, label: str) -> list[tuple[str, str, float, int]]:
    n = len(sw.design())
    rows = []
    direct(sweep(2, sw.stop_time))   # warm the imports and the FMU build cache of this process
    rows.append((label, "in-process run_scenario (reference)", direct(sw), n))
    rows.append((label, "in-process, [experiment] native = false", direct(sw, native=False), n))
    clear_cache()
    rows.append((label, "sweep, 1 worker (this process)", timed(sw, workers=1), n))
    shutdown_workers()
    rows.append((label, "sweep, 2 worker processes, cold", timed(sw, workers=2), n))
    rows.append((label, "sweep, 2 worker processes, warm", min(timed(sw, workers=2) for _ in range(2)), n))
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
    rows = measure(sweep(args.runs, args.stop_time), f"{args.runs} runs x {args.stop_time:g} s")
    rows += measure(sweep(args.short_runs, 0.05), f"{args.short_runs} runs x 0.05 s")
    shutdown_workers()
    capacity = parallel_capacity()
    print(f"after: load average {os.getloadavg()[0]:.2f}, parallel capacity {capacity:.2f} "
          "(other jobs on the machine limit the speed-up to it)")
    print()
    head = ("runs", "mode", "wall s", "runs/s", "s/run", "speed-up", "overhead/run")
    print(f"{head[0]:<20} {head[1]:<38} {head[2]:>8} {head[3]:>8} {head[4]:>8} {head[5]:>9} {head[6]:>13}")
    base: dict[str, float] = {}
    ref: dict[str, float] = {}
    for label, mode, wall, n in rows:
        if mode.startswith("in-process run_scenario"):
            ref[label] = wall / n
        if mode.startswith("sweep, 1 worker"):
            base[label] = wall
        speed = f"{base[label] / wall:.2f}" if label in base and not mode.startswith("in-process") else ""
        over = f"{(wall / n - ref[label]) * 1e3:+.1f} ms" if not mode.startswith("in-process") else ""
        print(f"{label:<20} {mode:<38} {wall:8.2f} {n / wall:8.2f} {wall / n:8.3f} {speed:>9} {over:>13}")
    print("\nspeed-up: against the sweep on 1 worker; overhead/run: wall time per run minus the in-process "
          "reference's (negative: reusing instances saves more than the sweep costs; for several workers it is "
          "per run of the whole sweep, so it includes the parallel gain)")


if __name__ == "__main__":
    main()
