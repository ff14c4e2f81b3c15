"""Closed loop speed: real-time factor of each paper scenario, and where the wall time goes.

    python benchmarks/closed_loop.py [--stop 3.0] [--repeat 3]

Each scenario runs with the plain Python components and with their compiled variants (components/compiled/,
chosen by components.compiled.compiled), and, as the floor, as one numba function (benchmarks/loop_monolith.py:
the FMUs' plant equations and the compiled components' steps, no master). The share per component is the time
inside its do_step, measured in a second, instrumented run (each stepper wrapped with a clock; a compiled
component's step is then its Python do_step, not the direct C call of the uninstrumented run). The master's share
is the rest of the loop: moving values between the components (batched get/set), checking them, recording.
The uninstrumented runs (best of --repeat) give the real-time factors.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from loop_monolith import best_time

from components.compiled import compiled
from cosim.formats.load import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["paper_smc_2hz", "paper_smc_10hz", "paper_rbf_2hz", "paper_rbf_10hz", "rig_rbf_2hz"]


def timed(stepper, totals: dict, name: str):
    clock = time.perf_counter

    def step(t: float, h: float) -> None:
        t0 = clock()
        stepper(t, h)
        totals[name] += clock() - t0
    return step


def run(name: str, stop: float, instrument: bool, variant=lambda sc: sc) -> tuple[float, dict[str, float]]:
    sc = variant(load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=stop))
    ex = sc.execution(csv=False, keep=False)
    totals: dict[str, float] = {}
    if instrument:
        for comp in ex.system.components:
            totals[comp.name] = 0.0
            original = comp.stepper
            comp.stepper = (lambda original=original, n=comp.name: timed(original(), totals, n))
    return ex.execute().loop_time, totals


def shares(title: str, name: str, stop: float, loop: float, variant) -> None:
    inst_loop, totals = run(name, stop, instrument=True, variant=variant)
    master = inst_loop - sum(totals.values())
    print(f"\n{name}, {title}: {stop / loop:.1f}x real time ({loop / (stop * 1000) * 1e6:.1f} us per step)")
    print(f"  {'component':<12} {'share':>6}  {'us/step':>8}")
    for comp, t in sorted(totals.items(), key=lambda kv: -kv[1]):
        print(f"  {comp:<12} {t / inst_loop:>6.1%}  {t / (stop * 1000) * 1e6:>8.1f}")
    print(f"  {'master':<12} {master / inst_loop:>6.1%}  {master / (stop * 1000) * 1e6:>8.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=3.0)
    ap.add_argument("--repeat", type=int, default=3, help="uninstrumented runs per variant; the fastest counts")
    args = ap.parse_args()
    print(f"{args.stop:g} s simulated at 1 ms; real-time factor = simulated s / wall s of the stepping loop")
    run("paper_rbf_2hz", 0.01, instrument=False, variant=compiled)      # compiled code loaded before timing
    rows = []
    for name in SCENARIOS:
        loops = {}
        for title, variant in (("Python components", lambda sc: sc), ("compiled components", compiled)):
            loops[title] = min(run(name, args.stop, False, variant)[0] for _ in range(args.repeat))
            shares(title, name, args.stop, loops[title], variant)
        floor = best_time(name, args.stop, args.repeat) if name.startswith("paper_") else math.nan
        rows.append((name, *(args.stop / t for t in loops.values()), args.stop / floor, loops["compiled components"] / floor))
    print("\nreal-time factor (simulated s per wall s), best of", args.repeat)
    print(f"| {'scenario':<15} | {'Python components':>17} | {'compiled (Python step)':>22} | {'monolith (numba)':>16} "
          f"| {'compiled / monolith':>19} |")
    print("|" + "-" * 17 + "|" + "|".join("-" * (w + 1) + ":" for w in (17, 22, 16, 19)) + "|")
    for name, py, comp, mono, ratio in rows:
        mono_s = f"{mono:.0f}x" if mono == mono else "-"
        ratio_s = f"{ratio:.1f}" if ratio == ratio else "-"
        print(f"| {name:<15} | {py:>16.0f}x | {comp:>21.0f}x | {mono_s:>16} | {ratio_s:>19} |")


if __name__ == "__main__":
    main()
