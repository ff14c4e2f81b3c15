"""Accuracy and cost of the coupling settings on the plant pair (valve + shank) against the monolithic plant.

The pair of tests/app/test_plant_coupled.py (u = 2 mA sin(2 pi 2 t), 1 s, shank first inside the loop) under
Gauss-Seidel, Jacobi, iterated Jacobi (IQN-ILS) and iterated Gauss-Seidel (Aitken; [experiment.coupling] with
its default tolerance 1e-9), each with zero-order hold and with linear input interpolation (both FMUs can
interpolate inputs), and Gauss-Seidel with only the shank's force interpolated, at 1, 0.5 and 0.1 ms.
Errors are the maximum absolute differences of F_L and phi at the communication points against
tests/reference_plant.py; wall time is the stepping loop alone (best of --repeat runs) and its ratio to
Gauss-Seidel at 0.1 ms in the same run. Prints Markdown tables (docs/model.md, "Iterative coupling on the plant
pair"): that one, the same at 1 ms with the command held over each step (the closed loop's case), and the tries per
step of each acceleration. Run: python benchmarks/coupling_accuracy.py [--repeat 2] [--stop 1.0]
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import reference_plant as ref                                                  # noqa: E402
from app.test_plant_coupled import AMPLITUDE, FREQUENCY, SineCommand, held_command, max_errors  # noqa: E402
from cosim.core.coupling_settings import Coupling                                # noqa: E402
from cosim.core.experiment import Experiment                                     # noqa: E402
from cosim.core.system import System                                             # noqa: E402
from cosim.fmi.cosimulation import FMUComponent                                  # noqa: E402
from cosim.master.coupling import IteratedAlgorithm                              # noqa: E402
from cosim.master.execution import Execution                                     # noqa: E402
from fmus.build import builtin_fmu                                               # noqa: E402

STEPS = (1e-3, 5e-4, 1e-4)
BASELINE = ("Gauss-Seidel", 1e-4)     # the setting the ratios refer to


@dataclass
class Row:
    setting: str
    step: float
    F_L: float             # max abs error, N
    phi: float             # max abs error, rad
    wall: float            # stepping loop, s
    iterations: float | None = None   # tries per macro step (iterated settings)


def plant_pair(approximation: str) -> System:
    """The pair with input_approximation `approximation` on both FMUs, or "shank-linear": linear on the shank's
    F_cyl only (the valve's command held, as a 1 kHz DAC holds it in the closed loop)."""
    shank, valve = ("linear", "zoh") if approximation == "shank-linear" else (approximation, approximation)
    system = System()
    system.add(SineCommand())
    system.add(FMUComponent("shank", builtin_fmu("shank"), parameters=ref.shank_defaults()), input_approximation=shank)
    system.add(FMUComponent("hydraulic_servo", builtin_fmu("hydraulic_servo"), parameters=ref.hydraulic_defaults()),
               input_approximation=valve)
    system.order = ["shank", "hydraulic_servo"]
    system.connect("command.u", "hydraulic_servo.u")
    system.connect("hydraulic_servo.F_rod", "shank.F_cyl")
    system.connect("shank.xc_dot", "hydraulic_servo.xc_dot")
    return system


def measure(setting: str, algorithm: str, step: float, approximation: str, coupling: Coupling | None,
            reference, stop: float, repeat: int) -> Row:
    best = None
    for _ in range(repeat):
        ex = Execution(plant_pair(approximation), Experiment(0.0, stop, step, algorithm, coupling=coupling),
                       record=["shank.phi", "hydraulic_servo.F_L"])
        df = ex.run()
        best = ex.result.loop_time if best is None else min(best, ex.result.loop_time)
    err = max_errors(df, reference)
    iterations = None
    if isinstance(ex.algorithm, IteratedAlgorithm) and ex.algorithm.iterated is not None:
        lp = ex.algorithm.iterated.loops[0]
        iterations = lp.iterations / lp.steps
    return Row(setting, step, err["hydraulic_servo.F_L"], err["shank.phi"], best, iterations)


SETTINGS: list[tuple[str, str, str, Coupling | None]] = [
    ("Gauss-Seidel", "gauss-seidel", "zoh", None),
    ("Jacobi", "jacobi", "zoh", None),
    ("iterated Jacobi (IQN-ILS)", "jacobi", "zoh", Coupling(acceleration="iqn-ils")),
    ("iterated Gauss-Seidel (Aitken)", "gauss-seidel", "zoh", Coupling(acceleration="aitken")),
    ("Gauss-Seidel, linear inputs", "gauss-seidel", "linear", None),
    ("Gauss-Seidel, linear F_cyl only", "gauss-seidel", "shank-linear", None),
    ("Jacobi, linear inputs", "jacobi", "linear", None),
    ("iterated Jacobi (IQN-ILS), linear inputs", "jacobi", "linear", Coupling(acceleration="iqn-ils")),
    ("iterated Gauss-Seidel (Aitken), linear inputs", "gauss-seidel", "linear", Coupling(acceleration="aitken")),
]


def coupling_rows(reference, stop: float, repeat: int, steps=STEPS) -> list[Row]:
    return [measure(name, alg, h, approx, coupling, reference, stop, repeat)
            for name, alg, approx, coupling in SETTINGS for h in steps]


HELD_SETTINGS: list[tuple[str, str, str, Coupling | None]] = [
    ("Gauss-Seidel", "gauss-seidel", "zoh", None),
    ("Gauss-Seidel, linear F_cyl only", "gauss-seidel", "shank-linear", None),
    ("iterated Gauss-Seidel (Aitken)", "gauss-seidel", "zoh", Coupling(acceleration="aitken")),
    ("iterated Gauss-Seidel (Aitken), linear F_cyl only", "gauss-seidel", "shank-linear",
     Coupling(acceleration="aitken")),
    ("Jacobi", "jacobi", "zoh", None),
    ("iterated Jacobi (IQN-ILS)", "jacobi", "zoh", Coupling(acceleration="iqn-ils")),
]


def held_rows(stop: float, repeat: int, step: float = 1e-3) -> list[Row]:
    """The closed loop's case: the valve's command held over each step (a 1 kHz DAC), so the errors are
    against the monolithic plant driven by exactly that held command: the coupling's own error."""
    t = np.linspace(0.0, stop, round(stop / 1e-4) + 1)
    refs = {lead: ref.solve_monolithic(held_command(step, lead), t) for lead in (0, 1)}
    return [measure(name, alg, step, approx, coupling, refs[1 if alg == "gauss-seidel" else 0], stop, repeat)
            for name, alg, approx, coupling in HELD_SETTINGS]


def acceleration_table(stop: float, step: float = 1e-3) -> str:
    """Tries per macro step of each acceleration, iterated Gauss-Seidel and Jacobi with linear inputs."""
    lines = ["| acceleration | Gauss-Seidel: tries per step (most) | Jacobi: tries per step (most) |", "|---|---|---|"]
    for acc in ("none", "aitken", "iqn-ils"):
        cells = []
        for alg in ("gauss-seidel", "jacobi"):
            ex = Execution(plant_pair("linear"), Experiment(0.0, stop, step, alg, coupling=Coupling(acceleration=acc)),
                           record=["shank.phi"])
            ex.run()
            lp = ex.algorithm.iterated.loops[0]
            cells.append(f"{lp.iterations / lp.steps:.2f} ({lp.most})")
        lines.append(f"| {acc} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


CONTROLLED = (1e-2, 1e-3)   # tolerances of step control ("error", linear inputs, max_step 5 ms): 0.39 / 0.24 N


def step_control_rows(reference, stop: float, repeat: int) -> list[Row]:
    """Step control (benchmarks/step_control.py, which has the full range): "error" with linear inputs; the step
    column is max_step, the tries column the steps taken (rejected included) per millisecond simulated."""
    from step_control import MAX_STEP, run
    from cosim.core.step_control_settings import StepControl

    rows = []
    for tol in CONTROLLED:
        control = StepControl(tolerance=tol, min_step=1e-6, max_step=MAX_STEP["linear"], method="error")
        r = min((run(stop, 1e-3, control, "linear") for _ in range(repeat)), key=lambda r: r["loop"])
        rows.append(Row(f"step control (error, tolerance {tol:g}), linear inputs", MAX_STEP["linear"], r["F_L"],
                        r["phi"], r["loop"], r["steps"] / (stop * 1e3)))
    return rows


ROW_SOURCES: list[Callable[..., list[Row]]] = [coupling_rows, step_control_rows]


def table(rows: list[Row], base: float | None = None) -> str:
    if base is None:
        base = next(r.wall for r in rows if (r.setting, r.step) == BASELINE)
    lines = ["| setting | step [ms] | max err F_L [N] | max err phi [rad] | tries per step | loop wall [s] | "
             "wall / GS 0.1 ms |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        tries = "" if r.iterations is None else f"{r.iterations:.2f}"
        lines.append(f"| {r.setting} | {r.step * 1e3:g} | {r.F_L:.3g} | {r.phi:.3g} | {tries} | {r.wall:.3g} | "
                     f"{r.wall / base:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs per setting; the fastest loop counts")
    parser.add_argument("--stop", type=float, default=1.0, help="simulated time, s")
    args = parser.parse_args()
    n = round(args.stop / 1e-4)
    reference = ref.solve_monolithic(ref.sine_command(AMPLITUDE, FREQUENCY), np.linspace(0.0, args.stop, n + 1))
    rows = [r for source in ROW_SOURCES for r in source(reference, args.stop, args.repeat)]
    print(table(rows))
    print("\nCommand held over each step (the closed loop's case), against the plant driven by the held command:\n")
    held = held_rows(args.stop, args.repeat)
    print(table(held, base=next(r.wall for r in rows if (r.setting, r.step) == BASELINE)))
    print("\nTries per step by acceleration (1 ms, linear inputs):\n")
    print(acceleration_table(args.stop))


if __name__ == "__main__":
    main()
