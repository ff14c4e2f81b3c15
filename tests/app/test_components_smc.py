"""SlidingModeController: the equivalent control cancels the nominal model exactly (Eq 23 corrected)."""
import numpy as np
import pytest

from components.smc import SlidingModeController


def _controller(**p):
    c = SlidingModeController("controller")
    c.set(p)
    c.setup(0.0, 1.0)
    c.exit_initialization()
    return c


def _set_inputs(c, rng):
    c.F_hat = rng.uniform(-300, 300)
    c.xv_hat = rng.uniform(-1e-3, 1e-3)
    c.xc_dot = rng.uniform(-0.05, 0.05)
    c.xc_ddot = rng.uniform(-1, 1)
    c.F_d = rng.uniform(-200, 200)
    c.F_d_dot = rng.uniform(-2e4, 2e4)
    c.F_d_ddot = rng.uniform(-1e6, 1e6)


def _s_dot(c, u):
    """ds/dt of Eq 20 from the Eq 15 model, computed directly (not from the o-coefficients)."""
    n1, n2, n3, n4 = c._n
    F, xv, v, a = c.F_hat, c.xv_hat, c.xc_dot, c.xc_ddot
    F_dot = n1 * xv - n2 * v - n3 * F + n4
    xv_dot = (c.k_s * u - xv) / c.tau
    e_dot = F_dot - c.F_d_dot
    e_ddot = n1 * xv_dot - n2 * a - n3 * F_dot - c.F_d_ddot
    scale = abs(c.c * e_dot) + abs(n1 * xv_dot) + abs(n3 * F_dot) + abs(c.F_d_ddot) + abs(n2 * a)
    return c.c * e_dot + e_ddot, scale


@pytest.mark.parametrize("cval", [200.0, 2000.0, 5000.0])
def test_equivalent_control_cancels_the_model(cval):
    rng = np.random.default_rng(1)
    c = _controller(c=cval, K=0.0, use_acceleration=1.0, u_max=1.0)
    for _ in range(50):
        _set_inputs(c, rng)
        c.do_step(0.0, 1e-3)
        sd, scale = _s_dot(c, c.u)
        assert abs(sd) <= 1e-12 * scale


def test_without_the_acceleration_term_the_residual_is_the_dropped_n2_xc_ddot():
    rng = np.random.default_rng(2)
    c = _controller(K=0.0, use_acceleration=0.0, u_max=1.0)
    for _ in range(20):
        _set_inputs(c, rng)
        c.do_step(0.0, 1e-3)
        sd, scale = _s_dot(c, c.u)
        assert sd == pytest.approx(-c._n[1] * c.xc_ddot, abs=1e-12 * scale)


def test_switching_term_gives_minus_K_sgn_s_and_the_boundary_layer_saturates():
    rng = np.random.default_rng(3)
    for phi in (0.0, 1e4):
        c = _controller(K=3e6, use_acceleration=1.0, u_max=1.0, boundary_layer=phi)
        for _ in range(20):
            _set_inputs(c, rng)
            c.do_step(0.0, 1e-3)
            sw = np.sign(c.s) if phi == 0 else np.clip(c.s / phi, -1, 1)
            sd, scale = _s_dot(c, c.u)
            assert sd == pytest.approx(-3e6 * sw, abs=1e-12 * scale)


def test_surface_and_error_outputs():
    c = _controller(c=1000.0)
    c.F_hat, c.xv_hat, c.xc_dot, c.F_d, c.F_d_dot = 110.0, 2e-4, 0.01, 100.0, 50.0
    c.do_step(0.0, 1e-3)
    n1, n2, n3, n4 = c._n
    e_dot = n1 * 2e-4 - n2 * 0.01 - n3 * 110.0 + n4 - 50.0
    assert c.e == pytest.approx(10.0)
    assert c.e_dot == pytest.approx(e_dot)
    assert c.s == pytest.approx(1000.0 * 10.0 + e_dot)


def test_command_saturates():
    c = _controller(K=1e12, u_max=0.01)
    for F in (1000.0, -1000.0, 0.0):
        c.F_hat = F
        c.do_step(0.0, 1e-3)
        assert c.s != 0.0
        assert c.u == -0.01 * np.sign(c.s)


def test_disturbance_estimate_is_cancelled_like_the_model():
    """With dF_L/dt = model + d (d constant) and d_hat = d, the equivalent control still gives s_dot = 0."""
    rng = np.random.default_rng(4)
    c = _controller(c=1500.0, K=0.0, use_acceleration=1.0, u_max=1.0)
    n1, n2, n3, n4 = c._n
    for _ in range(20):
        _set_inputs(c, rng)
        d = rng.uniform(-2e5, 2e5)
        c.d_hat = d
        c.do_step(0.0, 1e-3)
        F_dot = n1 * c.xv_hat - n2 * c.xc_dot - n3 * c.F_hat + n4 + d
        xv_dot = (c.k_s * c.u - c.xv_hat) / c.tau
        e_dot = F_dot - c.F_d_dot
        e_ddot = n1 * xv_dot - n2 * c.xc_ddot - n3 * F_dot - c.F_d_ddot
        assert c.e_dot == pytest.approx(e_dot)
        scale = abs(c.c * e_dot) + abs(n1 * xv_dot) + abs(n3 * F_dot) + abs(c.F_d_ddot)
        assert abs(c.c * e_dot + e_ddot) <= 1e-12 * scale


def test_one_sample_delay_applies_each_command_a_period_later():
    rng = np.random.default_rng(9)
    now, late = _controller(c=1500.0, K=3e6, u_max=1.0), _controller(c=1500.0, K=3e6, u_max=1.0, delay=1.0)
    previous = 0.0
    for _ in range(6):
        _set_inputs(now, rng)
        for name in ("F_hat", "xv_hat", "xc_dot", "xc_ddot", "F_d", "F_d_dot", "F_d_ddot"):
            setattr(late, name, getattr(now, name))
        now.do_step(0.0, 1e-3)
        late.do_step(0.0, 1e-3)
        assert late.u == previous and late.s == now.s
        previous = now.u


def test_a_delay_other_than_0_or_1_is_named():
    from cosim.core.errors import ConfigError
    with pytest.raises(ConfigError, match="delay = 2.0: the computation delay is 0 or 1 samples"):
        _controller(delay=2.0)
