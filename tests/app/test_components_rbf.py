"""RBFSlidingModeController: Gaussian features, gradient of the loss (finite difference), Eq 32 update."""
import math

import numpy as np
import pytest

from components.rbf_smc import RBFSlidingModeController


def _controller(**p):
    c = RBFSlidingModeController("controller")
    c.set({"u_max": 1.0, **p})
    c.setup(0.0, 1.0)
    c.exit_initialization()
    return c


def test_features_are_gaussians_with_the_stated_width_convention():
    c = _controller(n_nodes=5, scale_e=2.0, scale_edot=100.0, width=0.7)
    z = np.linspace(-1, 1, 5)
    h = c.features(2.0 * z[1], 100.0 * z[1]).copy()
    assert h[1] == pytest.approx(1.0)
    # distance between neighbouring diagonal centres: sqrt(2) * 0.5 in scaled units
    d2 = 2 * 0.5 ** 2
    assert h[0] == pytest.approx(math.exp(-d2 / (2 * 0.7 ** 2)))
    assert h[2] == pytest.approx(h[0])
    assert np.all((h > 0) & (h <= 1))


@pytest.mark.filterwarnings("error")
def test_features_far_outside_the_centres_are_zero_without_an_overflow():
    """A diverging loop's e and e_dot (1e200, -1e300): every h_j is 0, as exp(-inf) gives, and numpy warns of no
    overflow (the full report printed such warnings for its diverging tuning candidates)."""
    c = _controller()
    for e, e_dot in [(1e200, 0.0), (0.0, -1e300), (1e200, -1e300), (math.inf, 0.0)]:
        assert c.features(e, e_dot).tolist() == [0.0] * 5
    assert c.features(0.0, 0.0)[2] == 1.0


def test_gain_is_weights_times_features_plus_bias_clipped():
    c = _controller(n_nodes=3, bias=1e6, K_min=0.0)
    c.W[:] = [1e5, -2e5, 3e5]
    h = c.features(0.3, 10.0).copy()
    assert c.gain(h) == pytest.approx(1e6 + float(np.dot(c.W, h)))
    c.W[:] = -1e8
    assert c.gain(h) == 0.0


def _inputs(c, rng):
    c.F_hat = rng.uniform(-50, 50)
    c.xv_hat = rng.uniform(-1e-4, 1e-4)
    c.xc_dot = rng.uniform(-0.01, 0.01)
    c.F_d = rng.uniform(-50, 50)
    c.F_d_dot = rng.uniform(-1e3, 1e3)
    c.F_d_ddot = rng.uniform(-1e4, 1e4)


@pytest.mark.parametrize("phi", [0.0, 1e9])
def test_gradient_matches_a_finite_difference_of_the_loss(phi):
    """E(W) = 1/2 (e + dF/du (u(W) - u(W0)))^2, u(W) the actual control law (Eq 29), dF/du ~ o5 (Eq 31)."""
    rng = np.random.default_rng(5)
    c = _controller(n_nodes=5, bias=2e6, boundary_layer=phi)
    c.W[:] = rng.uniform(-1e5, 1e5, 5)
    for _ in range(10):
        _inputs(c, rng)
        e, e_dot, s = c.surface()
        sw = c.switch(s)
        h = c.features(e, e_dot).copy()
        W0 = c.W.copy()

        def u_of(W):
            c.W[:] = W
            return c._control(c.gain(h), sw)

        u0 = u_of(W0)
        assert abs(u0) < c.u_max

        def loss(W):
            return 0.5 * (e + c._o5 * (u_of(W) - u0)) ** 2

        grad = c.loss_gradient(e, sw, h)
        fd = np.empty(5)
        for j in range(5):
            d = np.zeros(5)
            d[j] = 1e3
            fd[j] = (loss(W0 + d) - loss(W0 - d)) / 2e3
        c.W[:] = W0
        assert np.allclose(grad, fd, rtol=1e-5, atol=1e-9 * max(1.0, abs(e)))
        assert np.allclose(grad, -e * sw * h)


def test_update_is_eq_32_with_the_new_weight_on_the_left():
    rng = np.random.default_rng(6)
    c = _controller(n_nodes=4, eta=50.0, momentum=0.3, bias=1e6)
    W_prev = c.W.copy()
    for _ in range(5):
        _inputs(c, rng)
        e, e_dot, s = c.surface()
        h = c.features(e, e_dot).copy()
        W = c.W.copy()
        K_expected = c.gain(h)
        c.do_step(0.0, 1e-3)
        assert c.K == pytest.approx(K_expected)
        expect = W + 50.0 * e * np.sign(s) * h + 0.3 * (W - W_prev)
        assert np.allclose(c.W, expect, rtol=1e-12, atol=1e-9)
        W_prev = W


def test_zero_learning_rate_is_the_smc_with_K_equal_to_the_bias():
    from components.smc import SlidingModeController
    rng = np.random.default_rng(7)
    r = _controller(eta=0.0, bias=4e6, c=1500.0)
    s = SlidingModeController("smc")
    s.set({"K": 4e6, "c": 1500.0, "u_max": 1.0})
    s.setup(0.0, 1.0)
    s.exit_initialization()
    for _ in range(10):
        _inputs(r, rng)
        for name in ("F_hat", "xv_hat", "xc_dot", "F_d", "F_d_dot", "F_d_ddot"):
            setattr(s, name, getattr(r, name))
        r.do_step(0.0, 1e-3)
        s.do_step(0.0, 1e-3)
        assert (r.u, r.s, r.e) == (s.u, s.s, s.e)


def test_leakage_is_the_sigma_modification_of_the_old_weight():
    rng = np.random.default_rng(8)
    c = _controller(n_nodes=3, eta=50.0, momentum=0.2, leakage=30.0)
    W_prev = c.W.copy()
    for _ in range(5):
        _inputs(c, rng)
        e, e_dot, s = c.surface()
        h = c.features(e, e_dot).copy()
        W = c.W.copy()
        c.do_step(0.0, 1e-3)
        expect = W + 50.0 * e * np.sign(s) * h + 0.2 * (W - W_prev) - 30.0 * 1e-3 * W
        assert np.allclose(c.W, expect, rtol=1e-12, atol=1e-9)
        W_prev = W


def test_with_leakage_a_persistent_error_leaves_the_gain_bounded():
    """A constant error e and sign of s: without leakage the gain drifts like eta e sw t; with sigma the weight
    settles at W = eta e sw h / (sigma h_step) (the fixed point of the update). K_min off, to see the drift."""
    def run(leakage):
        c = _controller(n_nodes=1, eta=10.0, momentum=0.0, bias=0.0, leakage=leakage, K_min=-1e30, scale_e=1e3,
                        scale_edot=1e9)
        c.F_hat, c.F_d = 10.0, 0.0
        Ks = []
        for _ in range(20000):
            c.do_step(0.0, 1e-3)
            Ks.append(c.K)
        return np.array(Ks), c
    free, _ = run(0.0)
    leaky, c = run(5.0)
    assert abs(free[-1]) > 1.9 * abs(free[len(free) // 2]) > 0.0      # grows without bound (linearly)
    h = float(c.features(c.e, c.e_dot)[0])
    sw = float(np.sign(c.s))
    assert leaky[-1] == pytest.approx(10.0 * 10.0 * sw * h / (5.0 * 1e-3) * h, rel=1e-3)
    assert abs(leaky[-1] - leaky[-1000]) < 1e-3 * leaky[-1]


def test_running_scales_follow_the_error_range_and_never_fall_below_the_floor():
    c = _controller(n_nodes=5, scale_e=5.0, scale_edot=500.0, scale_tau=0.1)
    c.F_hat, c.F_d = 100.0, 0.0                                 # a 100 N error, far outside +/-5 N
    for _ in range(2000):
        c.do_step(0.0, 1e-3)
    e_dot = c.e_dot
    assert 1.0 / c._inv_se == pytest.approx(2.0 * 100.0, rel=1e-6)          # 2 x RMS of a constant error
    assert 1.0 / c._inv_sd == pytest.approx(max(500.0, 2.0 * abs(e_dot)), rel=1e-6)
    c.F_hat = 0.0                                                # the error gone: back to the floor
    for _ in range(5000):
        c.do_step(0.0, 1e-3)
    assert 1.0 / c._inv_se == 5.0
