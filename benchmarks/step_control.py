"""Step control on the plant pair (hydraulic_servo + shank FMUs) against the monolithic reference.

    python benchmarks/step_control.py [--stop 1.0] [--quick]

The pair of tests/app/test_plant_coupled.py: u = 2 mA sin(2 pi 2 t) into the valve, F_rod -> shank.F_cyl,
shank.xc_dot -> valve.xc_dot, Gauss-Seidel with the shank first. Each row: steps taken (with step control:
accepted + rejected, every one a macro step of both FMUs), max |F_L - F_L,ref| and max |phi - phi_ref| over the
row's output times (the reference is solved at exactly those times), wall time of the run. Fixed steps first,
with inputs held (zoh) and with linear input interpolation; then step control ("error", and "energy" on the
bond F_rod / xc_dot) over a range of tolerances, with either; the last lines name the cheapest setting of each
kind that reaches 0.5 N.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests")]

import reference_plant as ref  # noqa: E402
from app.test_plant_coupled import AMPLITUDE, FREQUENCY  # noqa: E402
from coupling_accuracy import plant_pair  # noqa: E402
from cosim.core.experiment import Experiment  # noqa: E402
from cosim.core.step_control_settings import StepControl  # noqa: E402
from cosim.master.execution import Execution  # noqa: E402

TARGET = 0.5          # N, the goal for step control
FIXED = (1e-3, 5e-4, 2.5e-4, 2e-4, 1.25e-4, 1e-4)
FIXED_LINEAR = (2e-3, 1.6e-3, 1.25e-3, 1e-3)
MAX_STEP = {"zoh": 1e-3, "linear": 5e-3}
BOND = (("hydraulic_servo.F_rod", "shank.xc_dot"),)


def run(stop: float, step: float, control: StepControl | None, inputs: str) -> dict:
    ex = Execution(plant_pair(inputs), Experiment(stop=stop, step=step, algorithm="gauss-seidel", input_approximation=inputs,
                                       step_control=control), record=["hydraulic_servo.F_L", "shank.phi"])
    wall = time.perf_counter()
    df = ex.run()
    wall = time.perf_counter() - wall
    t = df["time"].to_numpy()
    reference = ref.solve_monolithic(ref.sine_command(AMPLITUDE, FREQUENCY), t)
    loop = ex.algorithm.loop
    return {"steps": ex.result.steps if loop is None else loop.accepted + loop.rejected,
            "rejected": 0 if loop is None else loop.rejected,
            "F_L": float(np.abs(df["hydraulic_servo.F_L"].to_numpy() - reference["hydraulic_servo.F_L"].to_numpy()).max()),
            "phi": float(np.abs(df["shank.phi"].to_numpy() - reference["shank.phi"].to_numpy()).max()),
            "wall": wall, "loop": ex.result.loop_time, "h": (loop.smallest, loop.largest) if loop is not None else (step, step)}


def settings(quick: bool) -> list[tuple[str, str, float, StepControl | None, str]]:
    """(group, name, first step, control, input approximation) of every row."""
    rows = []
    for inputs, steps in (("zoh", FIXED), ("linear", FIXED_LINEAR)):
        for h in (steps[:1] + steps[-1:] if quick else steps):
            rows.append((f"fixed, {inputs}", f"fixed {h * 1e3:g} ms, {inputs}", h, None, inputs))
    tolerances = {("error", "zoh"): (3e-4, 1e-4) if quick else (1e-3, 3e-4, 1.5e-4, 1e-4),
                  ("energy", "zoh"): (1e-5,) if quick else (1e-4, 1e-5, 1e-6),
                  ("error", "linear"): (5e-3,) if quick else (1e-2, 5e-3, 2e-3, 1e-3, 3e-4)}
    for (method, inputs), tols in tolerances.items():
        for tol in tols:
            control = StepControl(tolerance=tol, min_step=1e-6, max_step=MAX_STEP[inputs], method=method,
                                  bonds=BOND if method == "energy" else ())
            rows.append((f"{method}, {inputs}", f"step control {method}, tolerance {tol:g}, {inputs}",
                         1e-4 if inputs == "zoh" else 1e-3, control, inputs))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stop", type=float, default=1.0, help="simulated time, s")
    p.add_argument("--quick", action="store_true", help="fewer rows")
    args = p.parse_args(argv)
    rows = [(group, name, run(args.stop, h, control, inputs)) for group, name, h, control, inputs in
            settings(args.quick)]
    print(f"plant pair, u = 2 mA sin(2 pi 2 t), {args.stop:g} s, Gauss-Seidel (shank first); machine: shared")
    print()
    print("| setting | steps taken (rejected) | step, ms | max \\|F_L error\\|, N | max \\|phi error\\|, rad | wall, s |")
    print("|---|---|---|---|---|---|")
    for _, name, r in rows:
        print(f"| {name} | {r['steps']} ({r['rejected']}) | {r['h'][0] * 1e3:.3g} .. {r['h'][1] * 1e3:.3g} | "
              f"{r['F_L']:.3f} | {r['phi']:.2e} | {r['wall']:.2f} |")
    print()
    for group in dict.fromkeys(g for g, _, _ in rows):
        ok = [(r["steps"], name) for g, name, r in rows if g == group and r["F_L"] <= TARGET]
        print(f"cheapest {group} reaching {TARGET} N: " + ("{1} ({0} steps)".format(*min(ok)) if ok else "none"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
