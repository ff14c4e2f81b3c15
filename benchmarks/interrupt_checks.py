"""What taking signals every 2 ms costs the native kernel: a chain of N first-order-lag FMUs run in C, with the
kernel's clock checks and returns to Python (slice 2 ms, the default) and without them (slice 0, as before
issue 23), interleaved in one run, best of R; microseconds per component-step and the ratio.

    python benchmarks/interrupt_checks.py [--steps 200000] [--repeat 5]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from cosim.core.experiment import Experiment
from cosim.core.system import System
from cosim.fmi.cosimulation import FMUComponent
from cosim.master.execution import Execution
from cosim.master.native.runner import SLICE
from fmus.build import build_fmu

ROOT = Path(__file__).resolve().parents[1]


def _chain(fmu: Path, n: int) -> System:
    system = System()
    for i in range(n):
        system.add(FMUComponent(f"lag{i}", fmu))
        if i:
            system.connect(f"lag{i - 1}.y", f"lag{i}.u")
    return system


def _run(fmu: Path, n: int, steps: int, slice_: float) -> float:
    """Seconds of stepping, per component-step."""
    execution = Execution(_chain(fmu, n), Experiment(start=0.0, stop=steps * 1e-3, step=1e-3),
                          record=[f"lag{n - 1}.y"], keep=False)
    execution.initialize()
    try:
        execution._native.kernel.slice = slice_
        t0 = time.perf_counter()
        execution.run_steps(steps)
        return (time.perf_counter() - t0) / (steps * n)
    finally:
        execution.finish()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu(ROOT / "tests" / "fmus" / "first_order_lag", "2.0", out_dir=Path(tmp))
        print(f"{'N':>3} | {'no checks (us)':>14} | {'2 ms slices (us)':>16} | ratio")
        print("-" * 50)
        for n in (1, 4, 16):
            best = {0.0: float("inf"), SLICE: float("inf")}
            for _ in range(args.repeat):
                for slice_ in best:
                    best[slice_] = min(best[slice_], _run(fmu, n, args.steps // n, slice_))
            print(f"{n:>3} | {best[0.0] * 1e6:>14.4f} | {best[SLICE] * 1e6:>16.4f} | {best[SLICE] / best[0.0]:.3f}")


if __name__ == "__main__":
    main()
