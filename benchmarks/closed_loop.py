"""Closed loop speed: real-time factor of each paper scenario, and where the wall time goes.

    python benchmarks/closed_loop.py [--stop 3.0] [--repeat 3]

Each scenario runs with the plain Python components and with their compiled variants (components/compiled/,
chosen by load_scenario(..., compiled=)), each on the compiled Python step ([experiment] native = false) and in
the native kernel (cosim/master/native: FMUs and compiled components called from C, plain Python components called
back), and, as the floor, as one numba function (benchmarks/loop_monolith.py: the FMUs' plant equations and the
compiled components' steps, no master). "as shipped" is the scenario file as a user runs it (its own
compiled_components, the native kernel). The share per component is the time
inside its do_step, measured in a second, instrumented run (each stepper wrapped with a clock; a compiled
component's step is then its Python do_step, not the direct C call of the uninstrumented run). The master's share
is the rest of the loop: moving values between the components (batched get/set), checking them, recording.
The uninstrumented runs (best of --repeat) give the real-time factors.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

from loop_monolith import best_time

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


def run(name: str, stop: float, instrument: bool, variant: bool | None = None, native: bool = False
        ) -> tuple[float, dict[str, float]]:
    """`variant`: True the compiled components, False the plain ones, None the scenario's own choice."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=stop, compiled=variant)
    sc.experiment = dataclasses.replace(sc.experiment, native=native)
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
    run("paper_rbf_2hz", 0.01, instrument=False, variant=True)      # compiled code loaded before timing
    rows = []
    variants = (("Python components", False), ("compiled components", True))
    for name in SCENARIOS:
        factors = []
        for title, variant in variants:
            for native in (False, True):
                loop = min(run(name, args.stop, False, variant, native)[0] for _ in range(args.repeat))
                factors.append(args.stop / loop)
                if not native:
                    shares(f"{title}, Python step", name, args.stop, loop, variant)
        shipped = min(run(name, args.stop, False, None, True)[0] for _ in range(args.repeat))
        floor = best_time(name, args.stop, args.repeat) if name.startswith("paper_") else math.nan
        rows.append((name, *factors, args.stop / shipped, args.stop / floor))
    print("\nreal-time factor (simulated s per wall s), best of", args.repeat)
    heads = ("Python, Python step", "Python, native", "compiled, Python step", "compiled, native", "as shipped",
             "monolith (numba)", "monolith / compiled native")
    print("| scenario | " + " | ".join(heads) + " |")
    print("|---|" + "---:|" * len(heads))
    for name, *factors, mono in rows:
        cells = [f"{f:.0f}x" for f in factors]
        cells += [f"{mono:.0f}x", f"{mono / factors[3]:.1f}"] if mono == mono else ["-", "-"]
        print(f"| {name} | " + " | ".join(cells) + " |")

if __name__ == "__main__":
    main()
