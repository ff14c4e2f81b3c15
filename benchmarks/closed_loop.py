"""Closed loop speed: real-time factor of each paper scenario, and where the wall time goes.

    python benchmarks/closed_loop.py [--stop 3.0]

The share per component is the time inside its do_step, measured in a second, instrumented run (each
stepper wrapped with a clock). The master's share is the rest of the loop: moving values between the
components (batched get/set), checking them, recording. The uninstrumented run gives the real-time factor.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from cosim.formats.load import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["paper_smc_2hz", "paper_rbf_2hz", "paper_rbf_10hz", "rig_rbf_2hz"]


def timed(stepper, totals: dict, name: str):
    clock = time.perf_counter

    def step(t: float, h: float) -> None:
        t0 = clock()
        stepper(t, h)
        totals[name] += clock() - t0
    return step


def run(name: str, stop: float, instrument: bool) -> tuple[float, dict[str, float]]:
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=stop)
    ex = sc.execution(csv=False, keep=False)
    totals: dict[str, float] = {}
    if instrument:
        for comp in ex.system.components:
            totals[comp.name] = 0.0
            original = comp.stepper
            comp.stepper = (lambda original=original, n=comp.name: timed(original(), totals, n))
    return ex.execute().loop_time, totals


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=3.0)
    args = ap.parse_args()
    print(f"{args.stop:g} s simulated at 1 ms; real-time factor = simulated s / wall s of the stepping loop")
    for name in SCENARIOS:
        loop, _ = run(name, args.stop, instrument=False)
        inst_loop, totals = run(name, args.stop, instrument=True)
        master = inst_loop - sum(totals.values())
        print(f"\n{name}: {args.stop / loop:.1f}x real time ({loop / (args.stop * 1000) * 1e6:.0f} us per step)")
        print(f"  {'component':<12} {'share':>6}  {'us/step':>8}")
        for comp, t in sorted(totals.items(), key=lambda kv: -kv[1]):
            print(f"  {comp:<12} {t / inst_loop:>6.1%}  {t / (args.stop * 1000) * 1e6:>8.1f}")
        print(f"  {'master':<12} {master / inst_loop:>6.1%}  {master / (args.stop * 1000) * 1e6:>8.1f}")


if __name__ == "__main__":
    main()
