"""Independent numpy reference of the physical servo-cylinder plant (docs/model.md, "Physical plant").

Written from the documentation, not from fmus/servo_cylinder/model.c. States y = [p_1, p_2, x_v, x_c]:

    Q_1 = K_v [x_v+ r(p_s - p_1) - x_v- r(p_1)] + K_c (p_s - 2 p_1)          edges P-A, A-T
    Q_2 = K_v [x_v+ r(p_2) - x_v- r(p_s - p_2)] + K_c (2 p_2 - p_s)          edges B-T, P-B
    p_1' = lim(p_1, beta/(V0 + A1 x_c) (Q_1 - A1 v - C_in (p_1 - p_2) - C_ex p_1))      Eqs 3, 5
    p_2' = lim(p_2, beta/(V0 - A2 x_c) (-Q_2 + A2 v + C_in (p_1 - p_2) - C_ex p_2))     Eqs 4, 6
    x_v' = (k_s u - x_v) / tau,    x_c' = v                                             Eq 13

r(dp) = sgn(dp) sqrt(|dp|) outside the laminar region |dp| < p_tr, the odd cubic sqrt(p_tr) (5 z - z^3)/4 inside;
K_v = K_q / sqrt(p_s/2); lim() fades a derivative that drives a pressure towards p_v or p_relief to zero over
p_band (smoothstep of the room left).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np
from scipy.integrate import solve_ivp

import reference_plant as ref

STATE_NAMES = ("p_1", "p_2", "x_v", "x_c")


def defaults() -> dict[str, float]:
    """The parameter set of components/servo_cylinder.toml."""
    return ref.load_parameters("servo_cylinder")


def root(dp: float, p_tr: float) -> float:
    if abs(dp) >= p_tr:
        return math.copysign(math.sqrt(abs(dp)), dp)
    z = dp / p_tr
    return math.sqrt(p_tr) * z * (5.0 - z * z) / 4.0


def limit(p: float, rate: float, hp: Mapping[str, float]) -> float:
    room = (hp["p_relief"] - p) if rate > 0 else (p - hp["p_v"])
    z = min(max(room / hp["p_band"], 0.0), 1.0)
    return rate * z * z * (3.0 - 2.0 * z)


def flows(p1: float, p2: float, x_v: float, hp: Mapping[str, float]) -> tuple[float, float]:
    """(Q_1 into chamber 1, Q_2 out of chamber 2)."""
    K_v = hp["K_q"] / math.sqrt(hp["p_s"] / 2.0)
    ps, tr, K_c = hp["p_s"], hp["p_tr"], hp["K_c"]
    a, c = max(x_v, 0.0), max(-x_v, 0.0)
    q1 = K_v * (a * root(ps - p1, tr) - c * root(p1, tr)) + K_c * (ps - 2.0 * p1)
    q2 = K_v * (a * root(p2, tr) - c * root(ps - p2, tr)) + K_c * (2.0 * p2 - ps)
    return q1, q2


def rhs(y: np.ndarray, u: float, v: float, hp: Mapping[str, float], limited: bool = True) -> np.ndarray:
    p1, p2, x_v, x_c = y
    q1, q2 = flows(p1, p2, x_v, hp)
    cross = hp["C_in"] * (p1 - p2)
    d1 = hp["beta"] / (hp["V0"] + hp["A1"] * x_c) * (q1 - hp["A1"] * v - cross - hp["C_ex"] * p1)
    d2 = hp["beta"] / (hp["V0"] - hp["A2"] * x_c) * (-q2 + hp["A2"] * v + cross - hp["C_ex"] * p2)
    if limited:
        d1, d2 = limit(p1, d1, hp), limit(p2, d2, hp)
    return np.array([d1, d2, (hp["k_s"] * u - x_v) / hp["tau"], v])


def initial_state(hp: Mapping[str, float]) -> np.ndarray:
    """F_L0 with p_1 + p_2 = p_s, the reduced model's start (ref.pressures)."""
    _, p1, p2 = ref.pressures(hp["F_L0"], hp)
    return np.array([p1, p2, hp["x_v0"], hp["x_c0"]])


def solve_held(u: Callable[[float], float], v: Callable[[float], float], step: float, stop: float,
               hp: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """States at the communication points with u(t_k), v(t_k) held over each step (Radau, rtol 1e-10)."""
    n = int(round(stop / step))
    t = np.arange(n + 1) * step
    y = np.empty((n + 1, 4))
    y[0] = initial_state(hp)
    for k in range(n):
        uk, vk = u(t[k]), v(t[k])
        sol = solve_ivp(lambda _t, x: rhs(x, uk, vk, hp), (t[k], t[k + 1]), y[k], method="Radau",
                        rtol=1e-10, atol=[1e-2, 1e-2, 1e-12, 1e-14])
        y[k + 1] = sol.y[:, -1]
    return t, y
