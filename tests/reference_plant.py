"""Independent numpy/scipy reference of the exoskeleton ankle plant (docs/model.md).

Same equations as fmus/hydraulic_servo and fmus/shank, written once more from the documentation, so that the
co-simulation tests compare against a monolithic, tightly toleranced solution instead of against themselves.

States y = [F_L, x_v, phi, phi_dot]:

    x_v'     = (k_s u - x_v) / tau                                   (Eq 13)
    F_L'     = n1 x_v - n2 xc_dot - n3 F_L + n4                      (Eq 15, leakage as derived for Eq 7)
    J phi''  = M(phi) (F_L - F_f(xc_dot)) - m g r sin(phi)           (Eq 10, corrected)
    xc_dot   = M(phi) phi_dot,  M = dl/dphi                          (Eq 11, A3-A4)
    F_f      = [F_c + (F_s - F_c) exp(-(v/v_s)^2)] sgn(v) + b v       (Eq 12, even Stribeck exponent)

Parameters are plain dicts named as the FMU parameters; the defaults are read from components/*.toml.
`solve_monolithic` integrates piecewise between zero crossings of xc_dot (stick/slip, see its docstring).
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp
from paths import ROOT

STATE_NAMES = ("F_L", "x_v", "phi", "phi_dot")


def load_parameters(component: str) -> dict[str, float]:
    """The parameter set of components/<component>.toml."""
    with open(ROOT / "components" / f"{component}.toml", "rb") as f:
        return {k: float(v) for k, v in tomllib.load(f)["parameters"].items()}


def hydraulic_defaults() -> dict[str, float]:
    return load_parameters("hydraulic_servo")


def shank_defaults() -> dict[str, float]:
    return load_parameters("shank")


# hydraulic servo ------------------------------------------------------------------------------------
def total_leakage(hp: Mapping[str, float]) -> float:
    """C_tl = C_in + C_ex / 2, from Eqs 2-6 and 9 (the printed Eq 7 and Eq 14 differ from it)."""
    return hp["C_in"] + 0.5 * hp["C_ex"]


def coefficients(hp: Mapping[str, float]) -> tuple[float, float, float, float]:
    """n1..n4 of Eq 15 with the derived total leakage C_tl."""
    beta, A1, A2, V0 = hp["beta"], hp["A1"], hp["A2"], hp["V0"]
    k_ce2 = 2.0 * hp["K_c"] + 2.0 * total_leakage(hp)
    n1 = beta * (A1 + A2) * hp["K_q"] / V0
    n2 = beta * (A1 + A2) ** 2 / (2.0 * V0)
    n3 = beta * k_ce2 / V0
    n4 = -beta * k_ce2 * (A2 - A1) * hp["p_s"] / (2.0 * V0)
    return n1, n2, n3, n4


def friction(v: float | np.ndarray, hp: Mapping[str, float]) -> float | np.ndarray:
    """Eq 12 with the Stribeck exponent even in v; sgn(0) = 0."""
    stribeck = hp["F_c"] + (hp["F_s"] - hp["F_c"]) * np.exp(-(np.asarray(v) / hp["v_s"]) ** 2)
    return stribeck * np.sign(v) + hp["b"] * np.asarray(v)


def pressures(F_L: float | np.ndarray, hp: Mapping[str, float]) -> tuple:
    """p_L, p_1, p_2 from F_L = A1 p1 - A2 p2 (Eq 8) and p1 + p2 = p_s (Eq 9)."""
    A1, A2, p_s = hp["A1"], hp["A2"], hp["p_s"]
    p_L = (2.0 * np.asarray(F_L) + (A2 - A1) * p_s) / (A1 + A2)
    return p_L, 0.5 * (p_s + p_L), 0.5 * (p_s - p_L)


def blocked_piston(t: np.ndarray, u: float, hp: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Analytic F_L(t), x_v(t) for a constant command u and xc_dot = 0, from F_L0 and x_v0 (n3 != 1/tau)."""
    n1, _, n3, n4 = coefficients(hp)
    a = 1.0 / hp["tau"]
    x_ss = hp["k_s"] * u
    dx0 = hp["x_v0"] - x_ss
    F_ss = (n1 * x_ss + n4) / n3
    c2 = n1 * dx0 / (n3 - a)
    c1 = hp["F_L0"] - F_ss - c2
    x_v = x_ss + dx0 * np.exp(-a * t)
    F_L = F_ss + c1 * np.exp(-n3 * t) + c2 * np.exp(-a * t)
    return F_L, x_v


# shank geometry -------------------------------------------------------------------------------------
def geometry(phi: float | np.ndarray, sp: Mapping[str, float]) -> tuple:
    """l, M = dl/dphi and dM/dphi (Eqs A1-A4), phi measured from the downward vertical.

    d1 = (x1, x2) is fixed to the frame, d2 = (x3, x4) rides on the link and turns with it by phi.
    The included angle at the axis is psi = phi + psi0, psi0 = angle(d2) - angle(d1).
    """
    l1 = math.hypot(sp["x1"], sp["x2"])
    l2 = math.hypot(sp["x3"], sp["x4"])
    psi = np.asarray(phi) + (math.atan2(sp["x4"], sp["x3"]) - math.atan2(sp["x2"], sp["x1"]))
    l = np.sqrt(l1 * l1 + l2 * l2 - 2.0 * l1 * l2 * np.cos(psi))
    M = l1 * l2 * np.sin(psi) / l
    dM = (l1 * l2 * np.cos(psi) - M * M) / l
    return l, M, dM


def mounting_points(phi: float, sp: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Frame point d1 and the link point d2 rotated by phi (counter-clockwise), in the frame coordinates."""
    c, s = math.cos(phi), math.sin(phi)
    d1 = np.array([sp["x1"], sp["x2"]])
    d2 = np.array([c * sp["x3"] - s * sp["x4"], s * sp["x3"] + c * sp["x4"]])
    return d1, d2


# coupled plant --------------------------------------------------------------------------------------
STICK = 0


def friction_in_mode(v: float | np.ndarray, mode: int | np.ndarray, hp: Mapping[str, float]):
    """Eq 12 with sgn(xc_dot) replaced by the sliding direction `mode` (+1/-1); 0 (sticking) gives b v only."""
    stribeck = hp["F_c"] + (hp["F_s"] - hp["F_c"]) * np.exp(-(np.asarray(v) / hp["v_s"]) ** 2)
    return stribeck * mode + hp["b"] * np.asarray(v)


def required_friction(y: np.ndarray, hp: Mapping[str, float], sp: Mapping[str, float]) -> float:
    """The friction force that keeps the joint at rest: F_L - m g r sin(phi) / M."""
    _, M, _ = geometry(y[2], sp)
    return float(y[0] - sp["m"] * sp["g"] * sp["r"] * math.sin(y[2]) / M)


def rhs(t: float, y: np.ndarray, u: Callable[[float], float], hp: Mapping[str, float],
        sp: Mapping[str, float], mode: int | None = None) -> np.ndarray:
    """Right-hand side of the monolithic plant, y = [F_L, x_v, phi, phi_dot].

    mode None: Eq 12 with sgn(xc_dot) as printed; +1/-1: sliding in that direction (sgn fixed, smooth);
    STICK: the joint is held by static friction (phi_dot = 0, |required friction| <= F_s).
    """
    F_L, x_v, phi, phi_dot = y
    n1, n2, n3, n4 = coefficients(hp)
    _, M, _ = geometry(phi, sp)
    xc_dot = 0.0 if mode == STICK else M * phi_dot
    dF_L = n1 * x_v - n2 * xc_dot - n3 * F_L + n4
    dx_v = (hp["k_s"] * u(t) - x_v) / hp["tau"]
    if mode == STICK:
        return np.array([dF_L, dx_v, 0.0, 0.0])
    F_f = friction(xc_dot, hp) if mode is None else friction_in_mode(xc_dot, mode, hp)
    return np.array([dF_L, dx_v, phi_dot,
                     (M * (F_L - F_f) - sp["m"] * sp["g"] * sp["r"] * math.sin(phi)) / sp["J"]])


def _next_mode(y: np.ndarray, hp: Mapping[str, float], sp: Mapping[str, float]) -> int:
    """At xc_dot = 0: slide in the direction of the required friction if it exceeds F_s, else stick."""
    F_req = required_friction(y, hp, sp)
    return STICK if abs(F_req) <= hp["F_s"] else (1 if F_req > 0 else -1)


class MonolithicPlant:
    """The plant as one ODE in y = [F_L, x_v, phi, phi_dot], advanced in time with its friction mode.

    Eq 12's sgn is discontinuous at xc_dot = 0, which stiff solvers cannot step across reliably (Radau sticks at
    xc_dot ~ 0 with hundreds of newtons of unbalanced force). So the plant is integrated piecewise: between zero
    crossings of xc_dot (solve_ivp events) the sliding direction is fixed and the right-hand side smooth; at a
    crossing the joint either slides on (in the direction the unbalanced force pushes it) or sticks while the
    friction needed to hold it stays within F_s (the Filippov solution of Eq 12; sgn(0) is the set [-1, 1]).
    A co-simulation with sgn(0) = 0 chatters around the same solution.
    """

    def __init__(self, hp: Mapping[str, float] | None = None, sp: Mapping[str, float] | None = None, *,
                 method: str = "LSODA", rtol: float = 1e-10, atol: float | np.ndarray | None = None,
                 max_step: float = 1e-3, t0: float = 0.0) -> None:
        self.hp = dict(hydraulic_defaults() if hp is None else hp)
        self.sp = dict(shank_defaults() if sp is None else sp)
        self.method, self.rtol, self.max_step = method, rtol, max_step
        self.atol = np.array([1e-8, 1e-13, 1e-12, 1e-11]) if atol is None else atol
        self.t = float(t0)
        self.y = np.array([self.hp["F_L0"], self.hp["x_v0"], self.sp["phi0"], self.sp["phi_dot0"]], dtype=float)
        v0 = float(geometry(self.y[2], self.sp)[1]) * self.y[3]
        self.mode = self._next_mode() if v0 == 0.0 else (1 if v0 > 0 else -1)

    def _next_mode(self) -> int:
        return _next_mode(self.y, self.hp, self.sp)

    def _event(self) -> Callable:
        hp, sp = self.hp, self.sp
        if self.mode == STICK:
            def event(t_: float, y_: np.ndarray, *args) -> float:
                return abs(required_friction(y_, hp, sp)) - hp["F_s"]
            event.direction = 1.0
        else:
            def event(t_: float, y_: np.ndarray, *args) -> float:
                return float(geometry(y_[2], sp)[1] * y_[3])
            event.direction = -float(self.mode)
        event.terminal = True
        return event

    def advance(self, u: Callable[[float], float], t_end: float, t_eval: np.ndarray = (),
                max_segments: int = 100000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate from self.t to t_end; times, states (4 x N) and modes at the t_eval points in (t, t_end]
        (and at self.t if it is in t_eval)."""
        wanted = np.asarray(t_eval, dtype=float)
        wanted = wanted[(wanted >= self.t) & (wanted <= t_end)]
        points = np.union1d(wanted, [t_end])
        ts, ys, modes = [], [], []
        last = -math.inf
        for _ in range(max_segments):
            pending = points[(points >= self.t) & (points > last)]
            sol = solve_ivp(rhs, (self.t, t_end), self.y, method=self.method, t_eval=pending, rtol=self.rtol,
                            atol=self.atol, max_step=self.max_step, events=self._event(),
                            args=(u, self.hp, self.sp, self.mode))
            if not sol.success:
                raise RuntimeError(f"solve_ivp failed at t = {self.t}: {sol.message}")
            if len(sol.t):
                ts.append(sol.t)
                ys.append(sol.y)
                modes.append(np.full(len(sol.t), self.mode))
                last = sol.t[-1]
            if sol.status != 1:
                self.t, self.y = float(t_end), sol.y[:, -1].copy()
                break
            self.t, self.y = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
            if self.mode == STICK:
                self.mode = 1 if required_friction(self.y, self.hp, self.sp) > 0 else -1
            else:
                self.y[3] = 0.0
                self.mode = self._next_mode()
        else:
            raise RuntimeError(f"more than {max_segments} stick/slip segments (Zeno chattering?)")
        tt, yy, mm = np.concatenate(ts), np.concatenate(ys, axis=1), np.concatenate(modes)
        keep = np.isin(tt, wanted)
        return tt[keep], yy[:, keep], mm[keep]

    def outputs(self, u: float = 0.0) -> dict[str, float]:
        """Every FMU output at the current time and state (u only fills the hydraulic_servo.u column)."""
        row = outputs(np.array([self.t]), self.y[:, None], np.array([u]), self.hp, self.sp, np.array([self.mode]))
        return {k: float(v[0]) for k, v in row.items()}


def solve_monolithic(u: Callable[[float], float], t_eval: np.ndarray, hp: Mapping[str, float] | None = None,
                     sp: Mapping[str, float] | None = None, *, method: str = "LSODA", rtol: float = 1e-10,
                     atol: float | np.ndarray | None = None, max_step: float = 1e-3) -> pd.DataFrame:
    """Solve the plant for the command u(t) [A] and return the FMU outputs at t_eval (see MonolithicPlant).

    Columns use the co-simulation names: ``time``, ``hydraulic_servo.<var>``, ``shank.<var>``, plus
    ``friction_mode`` (+1/-1 sliding, 0 sticking).
    """
    t_eval = np.asarray(t_eval, dtype=float)
    plant = MonolithicPlant(hp, sp, method=method, rtol=rtol, atol=atol, max_step=max_step, t0=float(t_eval[0]))
    tt, yy, mm = plant.advance(u, float(t_eval[-1]), t_eval)
    return outputs(tt, yy, np.array([u(tk) for tk in tt]), plant.hp, plant.sp, mm)


def simulate_sampled(controller: Callable[[float, dict[str, float]], float], step: float, stop: float,
                     hp: Mapping[str, float] | None = None, sp: Mapping[str, float] | None = None,
                     **options) -> pd.DataFrame:
    """Closed loop with a sampled controller: u_k = controller(t_k, outputs at t_k), held over [t_k, t_k + step).

    The plant between samples is the monolithic reference (tight tolerances), so this is the loop without any
    co-simulation error; a few seconds per simulated second at a 1 ms step.
    """
    plant = MonolithicPlant(hp, sp, **options)
    rows = []
    n = int(round(stop / step))
    for k in range(n + 1):
        out = plant.outputs()
        u_k = float(controller(plant.t, out))
        out["hydraulic_servo.u"] = u_k
        rows.append(out)
        if k < n:
            plant.advance(lambda t, u_k=u_k: u_k, (k + 1) * step)
    return pd.DataFrame(rows)


def outputs(t: np.ndarray, y: np.ndarray, u: np.ndarray, hp: Mapping[str, float],
            sp: Mapping[str, float], mode: np.ndarray | None = None) -> pd.DataFrame:
    """Every FMU output from the state trajectory y (4 x N), the command u (N) and the friction mode (N)."""
    F_L, x_v, phi, phi_dot = y
    l, M, dM = geometry(phi, sp)
    xc_dot = M * phi_dot
    gravity = sp["m"] * sp["g"] * sp["r"] * np.sin(phi)
    if mode is None:
        F_f = friction(xc_dot, hp)
    else:
        F_f = np.where(mode == STICK, F_L - gravity / M, friction_in_mode(xc_dot, mode, hp))
    F_rod = F_L - F_f
    phi_ddot = (M * F_rod - gravity) / sp["J"]
    p_L, p_1, p_2 = pressures(F_L, hp)
    return pd.DataFrame({
        "time": t,
        "hydraulic_servo.u": u,
        "hydraulic_servo.F_L": F_L,
        "hydraulic_servo.F_f": F_f,
        "hydraulic_servo.F_rod": F_rod,
        "hydraulic_servo.x_v": x_v,
        "hydraulic_servo.p_L": p_L,
        "hydraulic_servo.p_1": p_1,
        "hydraulic_servo.p_2": p_2,
        "hydraulic_servo.q_L": hp["K_q"] * x_v - hp["K_c"] * p_L,
        "shank.phi": phi,
        "shank.phi_dot": phi_dot,
        "shank.l": l,
        "shank.x_c": l - sp["l_0"] - sp["x_c0"],
        "shank.xc_dot": xc_dot,
        "shank.M": M,
        "shank.xc_ddot": dM * phi_dot ** 2 + M * phi_ddot,
        "friction_mode": np.zeros(len(t), dtype=int) if mode is None else mode,
    })


def sine_command(amplitude: float = 2e-3, frequency: float = 2.0) -> Callable[[float], float]:
    """u(t) = amplitude sin(2 pi f t) [A]."""
    w = 2.0 * math.pi * frequency
    return lambda t: amplitude * math.sin(w * t)


if __name__ == "__main__":
    hp = hydraulic_defaults()
    print("n1..n4 =", coefficients(hp))
    df = solve_monolithic(sine_command(), np.linspace(0.0, 1.0, 1001))
    print(df.describe().T[["min", "max"]])
