"""FMI 3.0 event mode in co-simulation: cosim's step in pieces between events (cosim.master.events) against a plain
fmpy loop driving the same FMU the same way (the baseline), same run.

    python benchmarks/event_mode.py [--repeat 3]

The FMU is tests/fmus/ball_cs (bouncing ball, 11 bounces in 3 s), run for 3 s at communication steps of 1e-3,
1e-2 and 1e-1 s: alone (early return at each bounce), and with tests/fmus/switch_consumer integrating its
last_bounce (each bounce rolls the consumer back and steps it to the bounce). The baseline is a Python loop over
fmpy's FMU3Slave with the same calls for the ball alone (doStep, and at each bounce enterEventMode,
updateDiscreteStates, enterStepMode). Columns: the bounce times' largest error against the exact ones, the wall
time of each (best of --repeat, opening included), and cosim / baseline.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from cosim.formats.load import load_scenario  # noqa: E402
from fmi.test_hybrid_fmus import exact_bounces  # noqa: E402
from fmus.build import build_dir, build_fmu  # noqa: E402

STOP, STEPS = 3.0, (1e-3, 1e-2, 1e-1)


def fmpy_loop(path: Path, step: float) -> list[float]:
    md = read_model_description(str(path))
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(path)), modelIdentifier="ball_cs",
                    instanceName="ball")
    fmu.instantiate(eventModeUsed=True, earlyReturnAllowed=True)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterStepMode()
    t, k, bounces = 0.0, 0, []
    n = round(STOP / step)
    while k < n:
        event, _, early, last = fmu.doStep(t, (k + 1) * step - t)
        t = last if early else (k + 1) * step
        k += not early
        if event:
            fmu.enterEventMode()
            fmu.updateDiscreteStates()
            fmu.enterStepMode()
            bounces.append(t)
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    return bounces


def cosim_run(ball: Path, consumer: Path | None, step: float, folder: Path) -> list[float]:
    extra = (f'[components.use]\nfmu = "{consumer}"\nparameters = {{ u = -1.0 }}\n'
             '[[connections]]\nfrom = "ball.last_bounce"\nto = "use.u"\n') if consumer else ""
    path = folder / "ball.toml"
    path.write_text(f'[experiment]\nstop = {STOP}\nstep = {step}\nevent_mode = true\n'
                    f'[components.ball]\nfmu = "{ball}"\n{extra}[output]\nevents = true\n')
    frame = load_scenario(path).execution(csv=False).run()
    rows = frame[frame["ball.bounces"].diff() > 0]       # the row just after each bounce
    return list(rows["time"])


def best(repeat: int, run) -> tuple[float, list[float]]:
    times, result = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - t0)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    out = build_dir() / "test-fmus"
    ball = build_fmu(ROOT / "tests" / "fmus" / "ball_cs", "3.0", out_dir=out)
    consumer = build_fmu(ROOT / "tests" / "fmus" / "switch_consumer", "3.0", out_dir=out)
    exact = exact_bounces()
    print("| system | step (s) | bounce error fmpy loop (s) | bounce error cosim (s) | fmpy loop (s) | cosim (s) "
          "| cosim / loop |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for label, other in (("ball", None), ("ball + consumer", consumer)):
            for step in STEPS:
                base, loop_bounces = best(args.repeat, lambda: fmpy_loop(ball, step))
                ours, bounces = best(args.repeat, lambda: cosim_run(ball, other, step, Path(tmp)))
                errors = [max(abs(a - b) for a, b in zip(found, exact)) if len(found) == len(exact) else float("nan")
                          for found in (loop_bounces, bounces)]
                print(f"| {label} | {step:g} | {errors[0]:.1e} | {errors[1]:.1e} | {base:.3f} | {ours:.3f} "
                      f"| {ours / base:.2f} |")


if __name__ == "__main__":
    main()
