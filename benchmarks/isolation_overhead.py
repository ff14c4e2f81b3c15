"""Isolation overhead: microseconds per component-step, FMUs in process vs in worker processes.

    python benchmarks/isolation_overhead.py [--steps 20000] [--chain 1 2] [--load 0 2]

A chain of N first-order-lag FMUs (one RK4 sub-step each) runs through the engine four ways: in
process, isolated with the shared-memory channel (adaptive spin, the default), the same with the spin
pinned (COSIM_ISOLATION_SPIN=fixed: always spin the full bounded period before blocking, the channel
before it adapted) and isolated with the pipe channel. The loop time (without start-up) divided by
steps x N is the cost of one component-step; "x" is the ratio to the in-process run of the same load.
`--load K` runs K busy-loop processes meanwhile (one per core of a 2-core machine: "loaded").
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
from pathlib import Path

from cosim.master.execution import Execution, Experiment
from cosim.fmi.cosimulation import FMUComponent
from cosim.fmi.isolation.proxy import IsolatedFMUComponent
from cosim.core.system import System
from fmus.build import build_fmu

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3


def _busy() -> None:
    while True:
        pass


def loop_time(fmu: Path, n: int, steps: int, channel: str | None) -> float:
    """Seconds of the stepping loop for a chain of `n` lags; `channel` None runs them in process;
    "shm-fixed" is shm with the spin pinned."""
    os.environ["COSIM_ISOLATION_SPIN"] = "fixed" if channel == "shm-fixed" else "adaptive"
    channel = "shm" if channel == "shm-fixed" else channel
    system = System()
    params = {"T": 0.1, "y0": 1.0, "n_substeps": 1}
    for i in range(n):
        name = f"lag{i}"
        comp = (FMUComponent(name, fmu, parameters=params) if channel is None
                else IsolatedFMUComponent(name, fmu, parameters=params, channel=channel))
        system.add(comp)
    for i in range(1, n):
        system.connect(f"lag{i - 1}.y", f"lag{i}.u")
    ex = Execution(system, Experiment(0.0, steps * H, H), record=[f"lag{n - 1}.y"])
    return ex.execute().loop_time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--chain", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--load", type=int, nargs="+", default=[0], help="busy-loop processes during the runs")
    args = parser.parse_args()
    fmu = build_fmu(ROOT / "tests" / "fmus" / "first_order_lag", "2.0", out_dir=ROOT / "build" / "fmus" / "bench")
    print(f"first_order_lag FMU chain, {args.steps} steps, best of {args.repeat}; us per component-step; "
          f"load average before: {os.getloadavg()[0]:.1f}")
    channels = (None, "shm", "shm-fixed", "pipe")
    print(f"{'load':>4} {'FMUs':>5} {'in process':>11} {'shm':>8} {'x':>5} {'shm fixed spin':>15} {'x':>5} "
          f"{'pipe':>8} {'x':>5}")
    for load in args.load:
        busy = [multiprocessing.Process(target=_busy, daemon=True) for _ in range(load)]
        for p in busy:
            p.start()
        try:
            for n in args.chain:
                times: dict = {c: [] for c in channels}
                for _ in range(args.repeat):   # interleaved, so a burst of other load hits every channel alike
                    for channel in channels:
                        times[channel].append(loop_time(fmu, n, args.steps, channel))
                us = {c: min(t) / (args.steps * n) * 1e6 for c, t in times.items()}
                print(f"{load:>4} {n:>5} {us[None]:>11.2f} " + " ".join(
                    f"{us[c]:>{w}.2f} {us[c] / us[None]:>5.1f}" for c, w in (("shm", 8), ("shm-fixed", 15), ("pipe", 8))))
        finally:
            for p in busy:
                p.terminate()
                p.join()


if __name__ == "__main__":
    main()
