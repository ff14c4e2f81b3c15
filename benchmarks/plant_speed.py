"""Simulated seconds per wall-clock second of the plant FMUs at a 1 ms communication step.

Rows: each FMU's doStep alone in a plain C loop (inputs held; compiled here: the FMU's own cost, no Python), each
FMU alone in a raw fmpy loop (set inputs, doStep, get outputs every step), the coupled pair in a raw fmpy loop, and
the coupled pair on the cosim engine (Gauss-Seidel). Run: python benchmarks/plant_speed.py
"""
from __future__ import annotations

import argparse
import ctypes
import math
import subprocess
import shutil
import tempfile
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus.build import builtin_fmu

ROOT = Path(__file__).resolve().parents[1]
STEP = 1e-3


def parameters(component: str) -> dict[str, float]:
    with open(ROOT / "components" / f"{component}.toml", "rb") as f:
        return tomllib.load(f)["parameters"]


class Raw:
    """An FMI 2.0 co-simulation instance with the paper's parameters applied."""

    def __init__(self, name: str) -> None:
        path = str(builtin_fmu(name))
        md = read_model_description(path)
        self.dir = extract(path, unzipdir=tempfile.mkdtemp(prefix="bench_"))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, instanceName=name,
                             modelIdentifier=md.coSimulation.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        p = parameters(name)
        self.fmu.setReal([self.vr[k] for k in p], [float(v) for v in p.values()])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def refs(self, *names: str) -> list[int]:
        return [self.vr[n] for n in names]

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


DOSTEP_C = r"""
typedef int (*step_t)(void *, double, double, int);
int steps(void *inst, void *step, long n, double h) {
    for (long k = 0; k < n; k++)
        if (((step_t)step)(inst, (double)k * h, h, 1) > 1) return 1;
    return 0;
}
"""


def _c_loop() -> ctypes.CDLL:
    from fmus.build import find_compiler

    tmp = Path(tempfile.mkdtemp(prefix="bench_"))
    (tmp / "loop.c").write_text(DOSTEP_C)
    subprocess.run([*find_compiler(), "-O2", "-shared", "-fPIC", str(tmp / "loop.c"), "-o", str(tmp / "loop.so")],
                   check=True)
    lib = ctypes.CDLL(str(tmp / "loop.so"))
    lib.steps.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_double)
    return lib


def c_loop(name: str, inputs: dict[str, float], opened: list[Raw]) -> Callable[[float], None]:
    """fmi2DoStep of an instance of the FMU `name` (instantiated here, outside the timing, and put in `opened`)
    called from C, its inputs held at `inputs`."""
    lib, r = _c_loop(), Raw(name)
    opened.append(r)
    r.fmu.setReal(r.refs(*inputs), list(inputs.values()))
    step = ctypes.cast(r.fmu.dll.fmi2DoStep, ctypes.c_void_p).value

    def run(stop: float) -> None:
        assert lib.steps(r.fmu.component, step, int(round(stop / STEP)), STEP) == 0
    return run


def hydraulic_alone(stop: float) -> None:
    h = Raw("hydraulic_servo")
    vin, vout = h.refs("u", "xc_dot"), h.refs("F_L", "F_rod", "x_v")
    for k in range(int(round(stop / STEP))):
        t = k * STEP
        h.fmu.setReal(vin, [2e-3 * math.sin(4 * math.pi * t), 0.01 * math.cos(4 * math.pi * t)])
        h.fmu.doStep(t, STEP)
        h.fmu.getReal(vout)
    h.close()


def shank_alone(stop: float) -> None:
    s = Raw("shank")
    vin, vout = s.refs("F_cyl"), s.refs("phi", "xc_dot", "xc_ddot")
    for k in range(int(round(stop / STEP))):
        t = k * STEP
        s.fmu.setReal(vin, [500.0 * math.sin(4 * math.pi * t)])
        s.fmu.doStep(t, STEP)
        s.fmu.getReal(vout)
    s.close()


def pair_raw(stop: float) -> None:
    h, s = Raw("hydraulic_servo"), Raw("shank")
    h_in, h_out = h.refs("u", "xc_dot"), h.refs("F_rod")
    s_in, s_out = s.refs("F_cyl"), s.refs("xc_dot")
    xc_dot, F_rod = 0.0, 0.0
    for k in range(int(round(stop / STEP))):
        t = k * STEP
        s.fmu.setReal(s_in, [F_rod])
        s.fmu.doStep(t, STEP)
        (xc_dot,) = s.fmu.getReal(s_out)
        h.fmu.setReal(h_in, [2e-3 * math.sin(4 * math.pi * t), xc_dot])
        h.fmu.doStep(t, STEP)
        (F_rod,) = h.fmu.getReal(h_out)
    h.close()
    s.close()


def pair_engine(stop: float) -> None:
    from cosim.fmi.cosimulation import FMUComponent
    from cosim.core.system import System
    from cosim.master.simulation import simulate

    system = System()
    system.add(FMUComponent("shank", builtin_fmu("shank"), parameters=parameters("shank")))
    system.add(FMUComponent("hydraulic_servo", builtin_fmu("hydraulic_servo"),
                            parameters={**parameters("hydraulic_servo"), "F_L0": 300.0}))
    system.connect("hydraulic_servo.F_rod", "shank.F_cyl")
    system.connect("shank.xc_dot", "hydraulic_servo.xc_dot")
    simulate(system, start=0.0, stop=stop, step=STEP, algorithm="gauss-seidel",
             record=["shank.phi", "hydraulic_servo.F_L"])


def measure(run: Callable[[float], None], stop: float, repeat: int) -> float:
    """Best of `repeat` runs, in simulated seconds per wall second."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(stop)
        best = min(best, time.perf_counter() - t0)
    return stop / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case, best is reported (default 3)")
    args = parser.parse_args()
    builtin_fmu("hydraulic_servo")
    builtin_fmu("servo_cylinder")
    builtin_fmu("shank")
    opened: list[Raw] = []
    cases = [("hydraulic_servo doStep in a C loop (20 RK4 sub-steps/step)",
              c_loop("hydraulic_servo", {"u": 2e-3, "xc_dot": 0.01}, opened)),
             ("servo_cylinder doStep in a C loop (40 RK4 sub-steps/step)",
              c_loop("servo_cylinder", {"u": 2e-3, "xc_dot": 0.01}, opened)),
             ("shank doStep in a C loop (2 RK4 sub-steps/step)", c_loop("shank", {"F_cyl": 500.0}, opened)),
             ("hydraulic_servo alone (raw fmpy, 20 RK4 sub-steps/step)", hydraulic_alone),
             ("shank alone (raw fmpy, 2 RK4 sub-steps/step)", shank_alone),
             ("coupled pair (raw fmpy loop, Gauss-Seidel)", pair_raw),
             ("coupled pair (cosim engine, Gauss-Seidel)", pair_engine)]
    print(f"communication step {STEP * 1e3:g} ms, {args.stop:g} s simulated per run, best of {args.repeat}\n")
    print(f"| {'case':<60} | sim s / wall s | us per step |")
    print(f"|{'-' * 62}|----------------|-------------|")
    for label, run in cases:
        rate = measure(run, args.stop, args.repeat)
        print(f"| {label:<60} | {rate:14.1f} | {STEP / rate * 1e6:11.3f} |")
    for r in opened:
        r.close()


if __name__ == "__main__":
    main()
