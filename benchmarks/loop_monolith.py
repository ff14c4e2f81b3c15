"""The paper's closed loop as one numba function: the floor of benchmarks/closed_loop.py.

The plant equations of the two FMUs (fmus/hydraulic_servo/model.c: Eqs 1-9, 12-15; fmus/shank/model.c: Eqs 10-11,
A1-A4), integrated as fmus/common/model_core.c does (RK4, 20 sub-steps of 50 us in the valve, 2 of 0.5 ms in the
shank, inputs held over the step), and the compiled components' own step functions (components/compiled/) for the
reference, sensor, observer and controller, in the scenario's Gauss-Seidel order (reference, sensor, observer,
controller, shank, plant) at the same 1 ms: the loop with no master, no FMI and no Python in it.

    python benchmarks/loop_monolith.py [--stop 3.0]     # prints its deviation from the co-simulation
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from components.compiled import compiled, rbf_smc, smc
from components.compiled import observer as obs
from components.compiled import reference as ref
from components.compiled import sensor as sen
from cosim.formats.load import load_scenario

ROOT = Path(__file__).resolve().parents[1]
VALVE_SUBSTEP, SHANK_SUBSTEP = 5e-5, 5e-4     # max_substep of fmus/*/model.toml
# plant parameters: n1, n2, n3, n4, k_s, tau, F_c, F_s, v_s, b; shank: l1, l2, atan2(x4, x3), atan2(x2, x1), J, m, g, r
RECORDED = ("plant.F_L", "plant.x_v", "shank.phi", "shank.xc_dot", "controller.u")


@njit(cache=True)
def valve_rhs(p, F_L, x_v, u, v):
    return p[0] * x_v - p[1] * v - p[2] * F_L + p[3], (p[4] * u - x_v) / p[5]


@njit(cache=True)
def friction(p, v):
    ratio = v / p[8]
    sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    return (p[6] + (p[7] - p[6]) * math.exp(-ratio * ratio)) * sgn + p[9] * v


@njit(cache=True)
def geometry(q, phi):
    psi = phi + q[2] - q[3]
    k = q[0] * q[1]
    l = math.sqrt(q[0] * q[0] + q[1] * q[1] - 2.0 * k * math.cos(psi))
    M = k * math.sin(psi) / l
    return M, (k * math.cos(psi) - M * M) / l


@njit(cache=True)
def joint_acceleration(q, phi, M, F):
    return (M * F - q[5] * q[6] * q[7] * math.sin(phi)) / q[4]


@njit(cache=True)
def valve_step(p, x, u, v, h, n):
    """model_core.c core_do_step for the valve: n RK4 sub-steps with u and xc_dot held."""
    for s in range(n):
        a, b = h * s / n, h * (s + 1) / n
        hs = b - a
        k0 = valve_rhs(p, x[0], x[1], u, v)
        k1 = valve_rhs(p, x[0] + 0.5 * hs * k0[0], x[1] + 0.5 * hs * k0[1], u, v)
        k2 = valve_rhs(p, x[0] + 0.5 * hs * k1[0], x[1] + 0.5 * hs * k1[1], u, v)
        k3 = valve_rhs(p, x[0] + hs * k2[0], x[1] + hs * k2[1], u, v)
        x[0] += hs / 6.0 * (k0[0] + 2.0 * k1[0] + 2.0 * k2[0] + k3[0])
        x[1] += hs / 6.0 * (k0[1] + 2.0 * k1[1] + 2.0 * k2[1] + k3[1])


@njit(cache=True)
def shank_rhs(q, phi, w, F):
    M, _ = geometry(q, phi)
    return w, joint_acceleration(q, phi, M, F)


@njit(cache=True)
def shank_step(q, y, F, h, n):
    for s in range(n):
        a, b = h * s / n, h * (s + 1) / n
        hs = b - a
        k0 = shank_rhs(q, y[0], y[1], F)
        k1 = shank_rhs(q, y[0] + 0.5 * hs * k0[0], y[1] + 0.5 * hs * k0[1], F)
        k2 = shank_rhs(q, y[0] + 0.5 * hs * k1[0], y[1] + 0.5 * hs * k1[1], F)
        k3 = shank_rhs(q, y[0] + hs * k2[0], y[1] + hs * k2[1], F)
        y[0] += hs / 6.0 * (k0[0] + 2.0 * k1[0] + 2.0 * k2[0] + k3[0])
        y[1] += hs / 6.0 * (k0[1] + 2.0 * k1[1] + 2.0 * k2[1] + k3[1])


@njit(cache=True)
def shank_outputs(q, y, F):
    """(xc_dot, xc_ddot) of the shank's model_outputs."""
    M, dM = geometry(q, y[0])
    return M * y[1], dM * y[1] * y[1] + M * joint_acceleration(q, y[0], M, F)


@njit(cache=True)
def run(n_steps, h, p, q, x, y, rs, ro, ss, si, so, os_, oi, oo, cs, ci, co, rbf, u_at, record):
    """n_steps of the loop from the initialised states; record[k] = RECORDED after step k (row 0: the start)."""
    nv = max(1, int(math.ceil(h / VALVE_SUBSTEP - 1e-12)))
    nsh = max(1, int(math.ceil(h / SHANK_SUBSTEP - 1e-12)))
    xc_dot, _ = shank_outputs(q, y, 0.0)           # xc_dot = M phi_dot does not depend on the force
    F_rod = x[0] - friction(p, xc_dot)
    _, xc_ddot = shank_outputs(q, y, F_rod)
    record[0, 0], record[0, 1], record[0, 2], record[0, 3], record[0, 4] = x[0], x[1], y[0], xc_dot, co[u_at]
    for k in range(n_steps):
        t = k * h
        ref.sine(t, rs, ro)
        si[sen.F_ROD], si[sen.F_L], si[sen.XC_DOT] = F_rod, x[0], xc_dot
        sen.step(t, h, ss, si, so)
        oi[obs.F_MEAS], oi[obs.U], oi[obs.XC_DOT] = so[sen.F_MEAS], co[u_at], so[sen.XC_DOT_MEAS]
        obs.step(t, h, os_, oi, oo)
        ci[smc.F_HAT], ci[smc.XV_HAT], ci[smc.D_HAT] = oo[obs.F_HAT], oo[obs.XV_HAT], oo[obs.D_HAT]
        ci[smc.XC_DOT], ci[smc.XC_DDOT] = so[sen.XC_DOT_MEAS], xc_ddot
        ci[smc.F_D], ci[smc.F_D_DOT], ci[smc.F_D_DDOT] = ro[ref.F_D], ro[ref.F_D_DOT], ro[ref.F_D_DDOT]
        if rbf:
            rbf_smc.step(t, h, cs, ci, co)
        else:
            smc.step(t, h, cs, ci, co)
        shank_step(q, y, F_rod, h, nsh)
        xc_dot, xc_ddot = shank_outputs(q, y, F_rod)
        valve_step(p, x, co[u_at], xc_dot, h, nv)
        F_rod = x[0] - friction(p, xc_dot)
        record[k + 1, 0], record[k + 1, 1], record[k + 1, 2] = x[0], x[1], y[0]
        record[k + 1, 3], record[k + 1, 4] = xc_dot, co[u_at]


@dataclass
class Monolith:
    """The arrays of one paper loop, initialised as the co-simulation initialises it; run() steps it."""

    h: float
    n_steps: int
    args: tuple

    @classmethod
    def from_scenario(cls, name: str, stop: float) -> "Monolith":
        sc = compiled(load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=stop))
        pp, sp = sc.components["plant"].parameters, sc.components["shank"].parameters
        area, leak = pp["A1"] + pp["A2"], 2.0 * pp["K_c"] + 2.0 * pp["C_in"] + pp["C_ex"]
        p = np.array([pp["beta"] * area * pp["K_q"] / pp["V0"], pp["beta"] * area * area / (2.0 * pp["V0"]),
                      pp["beta"] * leak / pp["V0"], -pp["beta"] * leak * (pp["A2"] - pp["A1"]) * pp["p_s"] / (2.0 * pp["V0"]),
                      pp["k_s"], pp["tau"], pp["F_c"], pp["F_s"], pp["v_s"], pp["b"]])
        q = np.array([math.hypot(sp["x1"], sp["x2"]), math.hypot(sp["x3"], sp["x4"]), math.atan2(sp["x4"], sp["x3"]),
                      math.atan2(sp["x2"], sp["x1"]), sp["J"], sp["m"], sp["g"], sp["r"]])
        x = np.array([pp.get("F_L0", 0.0), pp.get("x_v0", 0.0)])
        y = np.array([sp.get("phi0", 0.0), sp.get("phi_dot0", 0.0)])
        exp = sc.experiment
        comps = {}
        for n in ("reference", "sensor", "observer", "controller"):
            c = comps[n] = sc.components[n].create()
            c.setup(exp.start, exp.stop)
            c.enter_initialization()
        xc_dot, _ = shank_outputs(q, y, x[0])
        comps["sensor"].set({"F_rod": x[0] - friction(p, xc_dot), "F_L": x[0], "xc_dot": xc_dot})
        for n in ("reference", "sensor", "observer", "controller"):
            if n == "observer":
                comps[n].set(dict(zip(("F_meas", "xc_dot"), comps["sensor"].get(["F_meas", "xc_dot_meas"]))))
            comps[n].exit_initialization()
        arrays = [a for n in ("reference", "sensor", "observer", "controller")
                  for a in (comps[n]._state, comps[n]._inputs, comps[n]._outputs)]
        del arrays[1]                                   # the reference has no inputs
        rbf = "rbf" in sc.components["controller"].cls
        u_at = rbf_smc.U if rbf else smc.U
        return cls(exp.step, exp.n_steps, (exp.n_steps, exp.step, p, q, x, y, *arrays, rbf, u_at))

    def run(self) -> np.ndarray:
        record = np.empty((self.n_steps + 1, len(RECORDED)))
        run(*self.args, record)
        return record


def best_time(name: str, stop: float, repeat: int = 3) -> float:
    """Wall time of the fastest of `repeat` runs (each from a fresh initialisation; compiled before)."""
    Monolith.from_scenario(name, 0.01).run()
    best = math.inf
    for _ in range(repeat):
        m = Monolith.from_scenario(name, stop)
        t0 = time.perf_counter()
        m.run()
        best = min(best, time.perf_counter() - t0)
    return best


def deviation(name: str, stop: float) -> dict[str, float]:
    """max |monolith - co-simulation| / max |co-simulation| per recorded signal, the co-simulation compiled."""
    from cosim.master.simulation import run_scenario

    mono = Monolith.from_scenario(name, stop).run()
    df = run_scenario(compiled(load_scenario(ROOT / "scenarios" / f"{name}.toml", stop_time=stop)), csv=False)
    out = {}
    for j, col in enumerate(RECORDED):
        ref_ = df[col].to_numpy()
        out[col] = float(np.abs(mono[:, j] - ref_).max() / np.abs(ref_).max())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=3.0)
    args = ap.parse_args()
    for name in ("paper_smc_2hz", "paper_rbf_10hz"):
        wall = best_time(name, args.stop)
        worst = max(deviation(name, min(args.stop, 0.5)).values())
        print(f"{name}: {args.stop / wall:.0f}x real time; deviation from the co-simulation {worst:.1e}")


if __name__ == "__main__":
    main()
