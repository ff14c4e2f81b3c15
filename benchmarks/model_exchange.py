"""Model-exchange FMUs: cosim's integrator (cosim.fmi.model_exchange) against fmpy.simulate_fmu with CVode, same run.

    python benchmarks/model_exchange.py [--quick] [--repeat 3] [--solver CVODE:BDF] [--jacobian-only]
                                        [--python-callbacks]

The test models of tests/fmus, built as FMI 2.0 and 3.0 model-exchange FMUs, each alone, rtol 1e-6 in both tools
(fmpy's default atol is rtol times the state's nominal, cosim's 1e-3 rtol), at communication (output) steps of
1e-3, 1e-2 and 1e-1 s:

- dahlquist x' = -x, 10 s: relative error of x(10 s) against exp(-10);
- van_der_pol (mu = 1), 20 s: max |x - x_ref| over the output points, x_ref from solve_ivp (DOP853, rtol 1e-12);
- bouncing_ball, 3 s: max error of the bounce times against the exact ones (fmpy: the times of its event rows);
- state_space (3 states, A with a rotation, no input), 5 s: max |x - expm(A t) x0| over the output points.

The "cosim path" column says where cosim's right-hand side and step ran (MEComponent.integration_path): "C, kernel"
(me_native.c, the native kernel calling the step), "C" (called from Python) or "Python" (Python callbacks;
--python-callbacks makes the C path unavailable, as on a machine without a C compiler, to compare the two).
Wall time covers what a user waits for: opening (extraction; cosim's MEComponent with validate=False, as fmpy's
simulate_fmu checks the schema only), initialisation, the run, the result; the ratio is fmpy's time over cosim's
(> 1: cosim is faster), each the best of --repeat runs, the two tools' runs alternated. van_der_pol and
state_space provide directional derivatives, so cosim's CVODE takes its Jacobian from them (fmpy's does not).

A second table: cosim with the FMU's Jacobian (solver jacobian = "fmu") against CVODE's difference quotients
("difference") on the models that provide one, Van der Pol also stiff (mu = 1000, 3000 s; reference Radau at
rtol 1e-10): error, integrator steps, right-hand sides (with the difference quotients' nx per Jacobian),
Jacobians, and the wall-time ratio difference / fmu.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import fmpy  # noqa: E402
from cosim.core.system import System  # noqa: E402
from cosim.fmi.me_native import library  # noqa: E402
from cosim.fmi.model_exchange import MEComponent  # noqa: E402
from cosim.master.simulation import simulate  # noqa: E402
from fmi.test_me_integrator import bounce_times  # noqa: E402
from fmus.build import build_dir, build_fmu  # noqa: E402

RTOL = 1e-6
STEPS = (1e-3, 1e-2, 1e-1)
STOP = {"dahlquist": 10.0, "van_der_pol": 20.0, "bouncing_ball": 3.0, "state_space": 5.0}
A = np.array([[-1.0, -2.0, 0.0], [1.0, -1.0, 0.0], [0.0, 0.0, -0.5]])
X0 = np.array([1.0, 0.0, 1.0])
SS_PARAMETERS = {f"a{i + 1}{j + 1}": A[i, j] for i in range(3) for j in range(3)} | \
    {f"x{i + 1}_0": X0[i] for i in range(3)}
PARAMETERS = {"dahlquist": {}, "van_der_pol": {}, "bouncing_ball": {}, "state_space": SS_PARAMETERS}


class Reference:
    """The exact (or tightly integrated) answer of each model, as an error function of (times, values, events)."""

    def __init__(self) -> None:
        self.vdp = solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0, STOP["van_der_pol"]),
                             [2.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
        self.bounces = bounce_times()

    def error(self, model: str, t: np.ndarray, x: np.ndarray, bounces: list[float]) -> float:
        if model == "dahlquist":
            return abs(x[-1, 0] / math.exp(-t[-1]) - 1.0)
        if model == "van_der_pol":
            return float(np.abs(x - self.vdp.sol(t).T).max())
        if model == "bouncing_ball":
            if len(bounces) != len(self.bounces):
                return math.inf
            return float(np.abs(np.array(bounces) - self.bounces).max())
        exact = np.array([scipy.linalg.expm(A * tk) @ X0 for tk in t])
        return float(np.abs(x - exact).max())


OUTPUTS = {"dahlquist": ["x"], "van_der_pol": ["x0", "x1"], "bouncing_ball": ["h", "bounces"],
           "state_space": ["y1", "y2", "y3"]}


def run_cosim(path: Path, model: str, h: float, solver: str) -> tuple[float, np.ndarray, np.ndarray, list[float], str]:
    wall = time.perf_counter()
    comp = MEComponent("m", path, parameters=PARAMETERS[model], solver=solver, rtol=RTOL, validate=False)
    system = System()
    system.add(comp)
    df = simulate(system, 0.0, STOP[model], h, record=[f"m.{n}" for n in OUTPUTS[model]])
    wall = time.perf_counter() - wall
    values = df[[f"m.{n}" for n in OUTPUTS[model]]].to_numpy()
    bounces = [t for t, kind in comp.event_log if kind == "state"]
    return wall, df["time"].to_numpy(), values[:, :2] if model == "bouncing_ball" else values, bounces, \
        comp.integration_path


def run_fmpy(path: Path, model: str, h: float) -> tuple[float, np.ndarray, np.ndarray, list[float]]:
    wall = time.perf_counter()
    start = {("x0" if model == "van_der_pol" else k): v for k, v in PARAMETERS[model].items()}
    result = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=RTOL,
                               stop_time=STOP[model], output_interval=h, output=OUTPUTS[model], start_values=start)
    wall = time.perf_counter() - wall
    t = result["time"]
    values = np.column_stack([result[n] for n in OUTPUTS[model]])
    bounces = []
    if model == "bouncing_ball":   # fmpy records a row at each event: the time where the count first rises
        count = result["bounces"]
        bounces = [float(t[i]) for i in range(1, len(t)) if count[i] > count[i - 1]]
    # rows at the output points only (fmpy adds rows at events)
    keep = np.isclose(np.round(t / h) * h, t, rtol=0, atol=1e-9)
    keep &= np.concatenate([[True], np.diff(t) > 0])
    return wall, t[keep], values[keep], bounces


JACOBIAN_CASES = (("van_der_pol", 1.0, 20.0), ("van_der_pol", 1000.0, 3000.0), ("state_space", None, 5.0))


def jacobian_table(versions: tuple[str, ...], repeat: int, solver: str) -> None:
    out = build_dir() / "test-fmus"
    print(f"\ncosim {solver}, rtol {RTOL:g}: the FMU's Jacobian (directional derivatives) against difference quotients;"
          f" wall: best of {repeat}; ratio = difference wall / fmu wall")
    print(f"{'model':<20} {'FMI':<4} {'jacobian':<10} {'error':>9} {'steps':>6} {'rhs':>6} {'jac':>4} {'wall s':>7} "
          f"{'ratio':>6}")
    for model, mu, stop in JACOBIAN_CASES:
        parameters = {"mu": mu} if mu is not None else SS_PARAMETERS
        t_ref = np.linspace(0.0, stop, 1001)
        if mu is not None:
            ref = solve_ivp(lambda t, x: [x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]], (0, stop), [2.0, 0.0],
                            method="Radau" if mu > 10 else "DOP853", rtol=1e-10 if mu > 10 else 1e-12, atol=1e-12,
                            t_eval=t_ref).y.T
        else:
            ref = np.array([scipy.linalg.expm(A * tk) @ X0 for tk in t_ref])
        names = OUTPUTS[model][:2]
        label = f"{model}" + (f" mu={mu:g}" if mu is not None else "")
        for version in versions:
            path = build_fmu(ROOT / "tests" / "fmus" / model, version, out_dir=out)
            walls = {}
            for jacobian in ("fmu", "difference"):
                best = math.inf
                for _ in range(repeat):
                    wall = time.perf_counter()
                    comp = MEComponent("m", path, parameters=parameters, solver=solver, rtol=RTOL, validate=False,
                                       jacobian=jacobian)
                    system = System()
                    system.add(comp)
                    df = simulate(system, 0.0, stop, stop / 1000, record=[f"m.{n}" for n in names])
                    best = min(best, time.perf_counter() - wall)
                walls[jacobian] = best
                error = float(np.abs(df[[f"m.{n}" for n in names]].to_numpy() - ref[:, :2]).max())
                st = comp.statistics
                ratio = f"{walls['difference'] / walls['fmu']:>6.2f}" if jacobian == "difference" else ""
                print(f"{label:<20} {version:<4} {jacobian:<10} {error:>9.2e} {st['steps']:>6} {st['rhs']:>6} "
                      f"{st['jacobians']:>4} {best:>7.3f} {ratio:>6}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the 1e-2 s step only, FMI 2.0 only")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the best wall time counts")
    parser.add_argument("--solver", default="CVODE:BDF", help="cosim's solver (CVODE:BDF, CVODE:Adams, LSODA, ...)")
    parser.add_argument("--jacobian-only", action="store_true", help="the Jacobian table only")
    parser.add_argument("--python-callbacks", action="store_true",
                        help="cosim's right-hand side as Python callbacks (the C path unavailable)")
    args = parser.parse_args()
    if args.python_callbacks:
        import cosim.fmi.model_exchange as me
        me.library = lambda: "off (--python-callbacks)"
    steps = (1e-2,) if args.quick else STEPS
    versions = ("2.0",) if args.quick else ("2.0", "3.0")
    if args.jacobian_only:
        jacobian_table(versions, args.repeat, args.solver)
        return
    reference = Reference()
    out = build_dir() / "test-fmus"
    library()   # me_native.c compiled (once, cached) before any run is timed
    print(f"cosim {args.solver} vs fmpy CVode (BDF), rtol {RTOL:g}; wall: best of {args.repeat}; "
          f"ratio = fmpy wall / cosim wall; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'model':<14} {'FMI':<4} {'step':>6} {'cosim path':<10} {'cosim error':>12} {'fmpy error':>12} "
          f"{'cosim s':>8} {'fmpy s':>8} {'ratio':>6}")
    for model in STOP:
        for version in versions:
            path = build_fmu(ROOT / "tests" / "fmus" / model, version, out_dir=out)
            for h in steps:
                pairs = [(run_cosim(path, model, h, args.solver), run_fmpy(path, model, h))
                         for _ in range(args.repeat)]   # alternated: a burst of load hits both tools
                cosim_runs, fmpy_runs = [p[0] for p in pairs], [p[1] for p in pairs]
                ours, theirs = min(r[0] for r in cosim_runs), min(r[0] for r in fmpy_runs)
                e_ours = reference.error(model, *cosim_runs[0][1:4])
                e_theirs = reference.error(model, *fmpy_runs[0][1:])
                print(f"{model:<14} {version:<4} {h:>6g} {cosim_runs[0][4]:<10} {e_ours:>12.2e} {e_theirs:>12.2e} "
                      f"{ours:>8.3f} {theirs:>8.3f} {theirs / ours:>6.2f}", flush=True)
    jacobian_table(versions, args.repeat, args.solver)


if __name__ == "__main__":
    main()
