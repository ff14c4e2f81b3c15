"""Master overhead: microseconds per component-step for a chain of N FMUs, engine vs hand-written fmpy loops.

    python benchmarks/master_overhead.py [--steps 10000] [--types-only] [--versions-only] [--native-only]
                                         [--recording-only]

The native table: the native kernel (cosim/master/native, the default), the compiled Python step
([experiment] native = false), a plain C loop over the same FMU instances (compiled here: the floor, what a
master written in C pays) and libcosim (libcosimpy, when installed), all on the same chain in one run.

Baselines, on the same FMUs and step: (1) fmpy's high-level API (setReal/doStep/getReal per
FMU and step), (2) the same FMI calls made straight into the library with preallocated ctypes
arrays: the cheapest loop Python can drive. The ratio is engine / baseline; below 1 means the
engine is faster than that loop.

The versions table: the same chain with FMI 2.0 and FMI 3.0 builds of the FMU, and the interpreted step
(cosim --debug run) against the compiled one. From Python, FMI 3.0 costs about 1.25x FMI 2.0 per component-step:
its calls take more arguments (fmi3DoStep 8 against fmi2DoStep's 4, every get and set one more), and ctypes
converts each argument on every call (60-100 ns each, measured on a no-op C function); both inline alike. In
the native kernel (the default), which calls the FMUs from C, FMI 3.0 costs 1.1x FMI 2.0.

The types table is the cost of a connection by variable type: a chain of N all-types Feedthrough
FMUs (tests/fmus_raw/all_types2, FMI 2.0) connected through their Real, Integer, Boolean or String
variables, the last output recorded; the ratio is against the Real chain of the same run.

The recording table: the chain VanDerPol (co-simulation) -> all-types Feedthrough -> Feedthrough in the native
kernel, recording every output (the default: the Feedthroughs' Integer, Boolean, String and Enumeration outputs
too, fetched, recorded and written as CSV in C, cosim/master/native/texts.py) against recording the three Float64
outputs vdp.x0, x.Real_output, y.Real_output only, and the compiled Python step recording every output; wall time
of the whole run with its CSV, of its stepping loop, and the run's CPU time, the ratios against Float64-only in the
same run.
"""
from __future__ import annotations

import argparse
import ctypes
import shutil
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.fmi.cosimulation import FMUComponent
from cosim.core.system import System
from fmus.build import build_fmu

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3


def engine(fmu: Path, n: int, steps: int, debug: bool = False, native: bool = False) -> float:
    system = System()
    for i in range(n):
        system.add(FMUComponent(f"lag{i}", fmu, parameters={"T": 0.1, "y0": 1.0, "n_substeps": 1}))
    for i in range(1, n):
        system.connect(f"lag{i - 1}.y", f"lag{i}.u")
    from cosim.master.execution import Execution, Experiment
    ex = Execution(system, Experiment(0.0, steps * H, H, native=native), record=[f"lag{n - 1}.y"], debug=debug)
    result = ex.execute()
    assert not native or any(note.endswith(" in C") for note in result.notes), result.notes
    return result.loop_time


def _slaves(fmu: Path, n: int, tmp: str):
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slaves = []
    for i in range(n):
        d = extract(str(fmu), f"{tmp}/{i}")
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"lag{i}")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.setReal([vr["T"], vr["y0"]], [0.1, 1.0])
        s.setInteger([vr["n_substeps"]], [1])
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append(s)
    return slaves, vr


def fmpy_api(fmu: Path, n: int, steps: int) -> float:
    tmp = tempfile.mkdtemp()
    slaves, vr = _slaves(fmu, n, tmp)
    u, y = [vr["u"]], [vr["y"]]
    out = [0.0] * n
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * H
        for i, s in enumerate(slaves):
            if i:
                s.setReal(u, [out[i - 1]])
            s.doStep(t, H)
            out[i] = s.getReal(y)[0]
    wall = time.perf_counter() - t0
    for s in slaves:
        s.terminate()
        s.freeInstance()
    shutil.rmtree(tmp, ignore_errors=True)
    return wall


def raw_ctypes(fmu: Path, n: int, steps: int) -> float:
    tmp = tempfile.mkdtemp()
    slaves, vr = _slaves(fmu, n, tmp)
    vu = (ctypes.c_uint * 1)(vr["u"])
    vy = (ctypes.c_uint * 1)(vr["y"])
    bufs = [(ctypes.c_double * 1)() for _ in range(n)]
    plan = [(s.dll.fmi2SetReal, s.dll.fmi2DoStep, s.dll.fmi2GetReal, s.component, bufs[i - 1] if i else None, bufs[i])
            for i, s in enumerate(slaves)]
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * H
        for set_, step, get, c, src, dst in plan:
            if src is not None:
                set_(c, vu, 1, src)
            step(c, t, H, 1)
            get(c, vy, 1, dst)
    wall = time.perf_counter() - t0
    for s in slaves:
        s.terminate()
        s.freeInstance()
    shutil.rmtree(tmp, ignore_errors=True)
    return wall


FLOOR_C = r"""
#include <stddef.h>
#include <stdint.h>
typedef int (*real_t)(void *, const unsigned *, size_t, double *);
typedef int (*step_t)(void *, double, double, int);
/* The chain in C: per step and FMU set u from the previous y, fmi2DoStep, get y; the last y kept per step. */
int chain(int n, void **inst, void **set, void **step, void **get, unsigned vu, unsigned vy, int64_t steps,
          double h, double *y, double *kept) {
    for (int64_t k = 0; k < steps; k++) {
        double t = (double)k * h;
        for (int i = 0; i < n; i++) {
            if (i && ((real_t)set[i])(inst[i], &vu, 1, &y[i - 1]) > 1) return 1;
            if (((step_t)step[i])(inst[i], t, h, 1) > 1) return 1;
            if (((real_t)get[i])(inst[i], &vy, 1, &y[i]) > 1) return 1;
        }
        kept[k % 1000] = y[n - 1];
    }
    return 0;
}
"""


def _floor_library(tmp: str) -> ctypes.CDLL:
    import subprocess

    from fmus.build import find_compiler

    src, lib = Path(tmp) / "floor.c", Path(tmp) / "floor.so"
    src.write_text(FLOOR_C)
    subprocess.run([*find_compiler(), "-O2", "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    return ctypes.CDLL(str(lib))


def c_floor(fmu: Path, n: int, steps: int) -> float:
    """The chain stepped by a plain C loop over the same FMU instances (set, doStep, get through their addresses)."""
    tmp = tempfile.mkdtemp()
    slaves, vr = _slaves(fmu, n, tmp)
    lib = _floor_library(tmp)
    pointers = ctypes.c_void_p * n

    def table(name: str):
        return pointers(*(ctypes.cast(getattr(s.dll, name), ctypes.c_void_p).value for s in slaves))
    inst = pointers(*(s.component for s in slaves))
    y, kept = (ctypes.c_double * n)(), (ctypes.c_double * 1000)()
    lib.chain.argtypes = (ctypes.c_int, pointers, pointers, pointers, pointers, ctypes.c_uint, ctypes.c_uint,
                          ctypes.c_int64, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p)
    sets, doSteps, gets = table("fmi2SetReal"), table("fmi2DoStep"), table("fmi2GetReal")
    t0 = time.perf_counter()
    status = lib.chain(n, inst, sets, doSteps, gets, vr["u"], vr["y"], steps, H, y, kept)
    wall = time.perf_counter() - t0
    assert status == 0
    for s in slaves:
        s.terminate()
        s.freeInstance()
    shutil.rmtree(tmp, ignore_errors=True)
    return wall


def libcosim_chain(fmu: Path, n: int, steps: int) -> float | None:
    """The chain in libcosim (libcosimpy), every step simulated in C++; None when libcosimpy is not installed."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError:
        return None
    log_output_level(CosimLogLevel.FATAL)    # the FMI Library's complaints about the FMU's XML are not ours here
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    index = []
    for i in range(n):
        index.append(ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name=f"lag{i}")))
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(index[0])}
    for i in index:
        ex.real_initial_value(i, refs["T"], 0.1)
        ex.real_initial_value(i, refs["y0"], 1.0)
        ex.integer_initial_value(i, refs["n_substeps"], 1)
    for a, b in zip(index, index[1:]):
        ex.connect_real_variables(a, refs["y"], b, refs["u"])
    ex.step(1)    # initialisation outside the timing
    t0 = time.perf_counter()
    ex.step(steps)
    return time.perf_counter() - t0


def native_table(fmu: Path, steps: int, repeat: int) -> None:
    print(f"\nthe native kernel against a C loop over the same FMUs and libcosim; {steps} steps, best of {repeat}; "
          "us per component-step")
    print(f"{'N':>3} | {'C floor':>7} | {'native':>7} | {'compiled':>8} | {'libcosim':>8} | {'native/floor':>12} | "
          f"{'compiled/native':>15} | {'libcosim/native':>15}")
    print("-" * 96)
    missing = False
    for n in (1, 4, 16):
        us = {}
        for label, fn in (("floor", c_floor), ("native", lambda f, n_, s: engine(f, n_, s, native=True)),
                          ("compiled", engine), ("libcosim", libcosim_chain)):
            times = [fn(fmu, n, steps) for _ in range(repeat)]
            us[label] = None if None in times else min(times) / (n * steps) * 1e6
        missing = us["libcosim"] is None
        lc = "-" if missing else f"{us['libcosim']:.3f}"
        lc_ratio = "-" if missing else f"{us['libcosim'] / us['native']:.1f}"
        print(f"{n:>3} | {us['floor']:>7.3f} | {us['native']:>7.3f} | {us['compiled']:>8.3f} | {lc:>8} | "
              f"{us['native'] / us['floor']:>12.2f} | {us['compiled'] / us['native']:>15.1f} | {lc_ratio:>15}")
    if missing:
        print("libcosim: libcosimpy is not installed (pip install libcosimpy), its column is empty")


def typed_chain(fmu: Path, n: int, steps: int, type_: str) -> float:
    """Loop time of N all-types FMUs chained through their `type_` input and output."""
    from cosim.master.execution import Execution, Experiment

    system = System()
    for i in range(n):
        system.add(FMUComponent(f"m{i}", fmu))
    for i in range(1, n):
        system.connect(f"m{i - 1}.{type_}_output", f"m{i}.{type_}_input")
    ex = Execution(system, Experiment(0.0, steps * H, H, native=False), record=[f"m{n - 1}.{type_}_output"])
    return ex.execute().loop_time


def types_table(steps: int, repeat: int) -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    from raw_fmus import build_all_types

    with tempfile.TemporaryDirectory() as d:
        fmu = build_all_types("2.0", Path(d))
        print(f"\nchain of N all-types Feedthrough FMUs (FMI 2.0) connected by one type, {steps} steps, "
              f"best of {repeat}; us per component-step")
        print(f"{'type':>8} | {'N':>3} | {'engine':>8} | {'vs Real':>7}")
        print("-" * 36)
        for n in (1, 4):
            real = None
            for type_ in ("Real", "Integer", "Boolean", "String"):
                try:
                    us = min(typed_chain(fmu, n, steps, type_) for _ in range(repeat)) / (n * steps) * 1e6
                except Exception as exc:   # an engine without support for the type
                    print(f"{type_:>8} | {n:>3} | fails: {type(exc).__name__}: {str(exc)[:60]}")
                    continue
                real = real or us
                print(f"{type_:>8} | {n:>3} | {us:>8.2f} | {us / real:>7.2f}")


def string_chain(vdp: Path, feedthrough: Path, steps: int, floats_only: bool,
                 native: bool) -> tuple[float, float, float]:
    """Wall time of VanDerPol -> Feedthrough -> Feedthrough with its CSV (every output or the three Float64 outputs
    recorded), its stepping loop's, and the run's CPU time (in this thread: what a loaded machine changes least)."""
    from cosim.master.execution import Execution, Experiment

    system = System()
    system.add(FMUComponent("vdp", vdp))
    system.add(FMUComponent("x", feedthrough))
    system.add(FMUComponent("y", feedthrough))
    system.connect("vdp.x0", "x.Real_input")
    system.connect("x.Real_output", "y.Real_input")
    record = ["vdp.x0", "x.Real_output", "y.Real_output"] if floats_only else None
    with tempfile.TemporaryDirectory() as d:
        ex = Execution(system, Experiment(0.0, steps * H, H, native=native), record=record, csv=Path(d) / "out.csv",
                       keep=False)
        t0, c0 = time.perf_counter(), time.thread_time()
        result = ex.execute()
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    assert not native or "native stepping: vdp, x, y in C" in result.notes, result.notes
    return wall, result.loop_time, cpu


def recording_table(steps: int, repeat: int) -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    from raw_fmus import build_all_types

    with tempfile.TemporaryDirectory() as d:
        vdp, feedthrough = build_fmu(ROOT / "tests" / "fmus" / "van_der_pol", out_dir=Path(d)), \
            build_all_types("2.0", Path(d))
        print(f"\nVanDerPol -> Feedthrough -> Feedthrough (FMI 2.0), {steps} steps, best of {repeat}; s of the whole "
              "run with its CSV (wall), of its stepping loop (loop) and CPU s of the whole run (cpu), ratios against "
              "Float64 only")
        print(f"{'recording':>22} | {'executor':>8} | {'wall':>6} | {'ratio':>5} | {'loop':>6} | {'ratio':>5} | "
              f"{'cpu':>6} | {'ratio':>5}")
        print("-" * 84)
        configs = (("Float64 outputs only", True, True), ("every output (default)", False, True),
                   ("every output (default)", False, False))
        runs: list[list[tuple[float, float, float]]] = [[] for _ in configs]
        for _ in range(repeat):      # interleaved: a machine whose load changes weighs on every row alike
            for c, (_, floats_only, native) in enumerate(configs):
                runs[c].append(string_chain(vdp, feedthrough, steps, floats_only, native))
        base = None
        for (label, _, native), times in zip(configs, runs):
            best = [min(r[i] for r in times) for i in range(3)]
            base = base or best
            print(f"{label:>22} | {'native' if native else 'compiled':>8} | "
                  + " | ".join(f"{x:>6.3f} | {x / b:>5.2f}" for x, b in zip(best, base)))


def versions_table(steps: int, repeat: int) -> None:
    with tempfile.TemporaryDirectory() as d:
        fmus = {v: build_fmu(ROOT / "tests" / "fmus" / "first_order_lag", v, out_dir=Path(d)) for v in ("2.0", "3.0")}
        print(f"\nFMI 2.0 vs FMI 3.0 builds of the same FMU on the compiled Python step and in the native kernel, "
              f"compiled vs interpreted step (FMI 2.0); {steps} steps, best of {repeat}; us per component-step")
        print(f"{'N':>3} | {'FMI 2.0':>8} | {'FMI 3.0':>8} | {'3.0/2.0':>7} | {'native 2.0':>10} | {'native 3.0':>10} | "
              f"{'3.0/2.0':>7} | {'interpreted':>11} | {'interp/comp':>11}")
        print("-" * 106)
        for n in (1, 4, 16):
            us = {}
            for label, fmu, debug, native in (("2.0", fmus["2.0"], False, False), ("3.0", fmus["3.0"], False, False),
                                              ("n2.0", fmus["2.0"], False, True), ("n3.0", fmus["3.0"], False, True),
                                              ("interp", fmus["2.0"], True, False)):
                us[label] = min(engine(fmu, n, steps, debug, native) for _ in range(repeat)) / (n * steps) * 1e6
            print(f"{n:>3} | {us['2.0']:>8.2f} | {us['3.0']:>8.2f} | {us['3.0'] / us['2.0']:>7.2f} | "
                  f"{us['n2.0']:>10.3f} | {us['n3.0']:>10.3f} | {us['n3.0'] / us['n2.0']:>7.2f} | "
                  f"{us['interp']:>11.2f} | {us['interp'] / us['2.0']:>11.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3, help="best of R runs")
    ap.add_argument("--types-only", action="store_true", help="only the table by connection type")
    ap.add_argument("--versions-only", action="store_true", help="only the FMI 2.0 / 3.0 / interpreted table")
    ap.add_argument("--native-only", action="store_true", help="only the native kernel / C floor / libcosim table")
    ap.add_argument("--recording-only", action="store_true", help="only the table by what is recorded")
    args = ap.parse_args()
    if args.recording_only:
        recording_table(args.steps, args.repeat)
        return
    if args.native_only:
        with tempfile.TemporaryDirectory() as d:
            native_table(build_fmu(ROOT / "tests" / "fmus" / "first_order_lag", out_dir=Path(d)), args.steps,
                         args.repeat)
        return
    if args.versions_only:
        versions_table(args.steps, args.repeat)
        return
    if args.types_only:
        types_table(args.steps, args.repeat)
        return
    with tempfile.TemporaryDirectory() as d:
        fmu = build_fmu(ROOT / "tests" / "fmus" / "first_order_lag", out_dir=Path(d))
        print(f"chain of N first-order-lag FMUs (FMI 2.0, 1 RK4 sub-step), {args.steps} steps of {H:g} s, "
              f"best of {args.repeat}; us per component-step")
        print(f"{'N':>3} | {'engine':>8} | {'fmpy API':>8} | {'raw ctypes':>10} | {'engine/fmpy':>11} | {'engine/raw':>10}")
        print("-" * 67)
        for n in (1, 4, 16):
            us = {}
            for label, fn in (("engine", engine), ("fmpy", fmpy_api), ("raw", raw_ctypes)):
                us[label] = min(fn(fmu, n, args.steps) for _ in range(args.repeat)) / (n * args.steps) * 1e6
            print(f"{n:>3} | {us['engine']:>8.2f} | {us['fmpy']:>8.2f} | {us['raw']:>10.2f} | "
                  f"{us['engine'] / us['fmpy']:>11.2f} | {us['engine'] / us['raw']:>10.2f}")
        native_table(fmu, args.steps, args.repeat)
    versions_table(args.steps, args.repeat)
    types_table(args.steps, args.repeat)
    recording_table(args.steps, args.repeat)


if __name__ == "__main__":
    main()
