"""SlidingModeObserver against an exact simulation of the Eq 16 plant."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from components.hydraulics import coefficients
from components.observer import SlidingModeObserver, discretise

P = dict(beta=1.517e9, A1=3.25e-4, A2=2.10e-4, V0=3.0e-5, K_q=18.2e-3, K_c=2.0e-11, C_t=1.5e-14, p_s=6.0e6)
K_S, TAU, H = 1.54, 3.5e-3, 1e-3


def _plant(n, z0, u_seq, v_fun):
    """Eq 16 integrated with solve_ivp (tight tolerances), u held over each period; samples at k*H."""
    n1, n2, n3, n4 = n
    z = np.array(z0, float)
    out = [z.copy()]
    for k, u in enumerate(u_seq):
        def f(t, y):
            return [n1 * y[1] - n2 * v_fun(t) - n3 * y[0] + n4, (K_S * u - y[1]) / TAU]
        z = solve_ivp(f, (k * H, (k + 1) * H), z, method="DOP853", rtol=1e-10, atol=[1e-9, 1e-14]).y[:, -1]
        out.append(z.copy())
    return np.array(out)


def _observer(**p):
    o = SlidingModeObserver("observer")
    o.set({**P, "k_s": K_S, "tau": TAU, **p})
    o.setup(0.0, 1.0)
    o.exit_initialization()
    return o


def _run(o, z, u_seq, v_fun):
    est = [(o.F_hat, o.xv_hat)]
    for k in range(1, len(z)):
        o.F_meas = z[k, 0]
        o.u = u_seq[k - 1]
        o.xc_dot = v_fun(k * H)
        o.do_step(k * H, H)
        est.append((o.F_hat, o.xv_hat))
    return np.array(est)


def test_discretisation_is_the_exact_zoh_solution():
    n1, n2, n3, n4 = coefficients(**P)
    Phi, Gam = discretise(n1, n3, TAU, H)
    z0, u, v = np.array([100.0, 1e-3]), 2e-3, 0.01
    exact = solve_ivp(lambda t, y: [n1 * y[1] - n2 * v - n3 * y[0] + n4, (K_S * u - y[1]) / TAU],
                      (0, H), z0, method="Radau", rtol=1e-12, atol=[1e-10, 1e-15]).y[:, -1]
    w = np.array([K_S * u, n4 - n2 * v])
    assert np.allclose(np.array(Phi) @ z0 + np.array(Gam) @ w, exact, rtol=1e-8)


@pytest.mark.parametrize("gains", [dict(eps1=500.0, eps2=2e-6), dict(eps1=1000.0, eps2=0.0),
                                   dict(eps1=300.0, eps2=1e-6, k1=200.0, k2=1e-4)])
def test_observer_converges_on_the_known_plant(gains):
    n = coefficients(**P)
    rng = np.random.default_rng(0)
    u_seq = np.repeat(rng.uniform(-2e-3, 2e-3, 20), 10)              # steps of 10 ms
    v_fun = lambda t: 0.01                                            # noqa: E731  (constant velocity)
    z = _plant(n, [200.0, 1e-3], u_seq, v_fun)
    o = _observer(F0=0.0, xv0=-1e-3, **gains)                          # wrong initial estimates
    est = _run(o, z, u_seq, v_fun)
    err = np.abs(est - z)
    assert err[0, 0] == 200.0
    tail = slice(100, None)                                           # after 100 ms
    assert err[tail, 0].max() < 1e-3 * 200.0 + 2 * H * gains.get("k1", 0.0)
    assert err[tail, 1].max() < 2e-3 * 2e-3 + 2 * H * gains.get("k2", 0.0)


def test_observer_error_stays_small_with_a_varying_velocity():
    n = coefficients(**P)
    u_seq = 1e-3 * np.sin(2 * np.pi * 2 * np.arange(300) * H)
    v_fun = lambda t: 0.02 * np.sin(2 * np.pi * 2 * t)                # noqa: E731
    z = _plant(n, [0.0, 0.0], u_seq, v_fun)
    est = _run(_observer(eps1=500.0), z, u_seq, v_fun)
    # the observer takes the velocity as the mean of its end samples: second-order error per step
    assert np.abs(est[50:, 0] - z[50:, 0]).max() < 0.5


def test_friction_compensation_recovers_F_L_from_the_rod_force():
    n = coefficients(**P)
    u_seq = np.full(200, 1e-3)
    v = 0.01
    z = _plant(n, [300.0, 1.54e-3], u_seq, lambda t: v)
    o = _observer(eps1=500.0, b_hat=1.0e4, F_c_hat=4.0, F_s_hat=6.0, v_s_hat=0.01)
    F_f = (4.0 + 2.0 * np.exp(-1.0)) + 1.0e4 * v
    est = [0.0]
    for k in range(1, len(z)):
        o.F_meas, o.u, o.xc_dot = z[k, 0] - F_f, u_seq[k - 1], v
        o.do_step(k * H, H)
        est.append(o.F_hat)
    assert abs(est[-1] - z[-1, 0]) < 1e-6 * 300


def test_disturbance_state_absorbs_a_flow_gain_error():
    """Plant K_q 20 % above the observer's: with eps3 > 0 d_hat converges to the model error of dF_L/dt."""
    n_true = coefficients(**{**P, "K_q": P["K_q"] * 1.2})
    n_nom = coefficients(**P)
    u_seq = np.full(400, 1e-3)
    z = _plant(n_true, [0.0, 0.0], u_seq, lambda t: 0.0)
    o = _observer(eps1=1000.0, eps3=1.0e6)
    est = []
    for k in range(1, len(z)):
        o.F_meas, o.u, o.xc_dot = z[k, 0], u_seq[k - 1], 0.0
        o.do_step(k * H, H)
        est.append((o.F_hat, o.xv_hat, o.d_hat))
    F, xv, d = est[-1]
    d_true = (n_true[0] - n_nom[0]) * z[-1, 1]          # the part of n1 x_v the nominal model misses
    assert d == pytest.approx(d_true, rel=0.02)
    assert F == pytest.approx(z[-1, 0], rel=1e-6)
