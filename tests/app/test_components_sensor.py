"""ForceSensor: noise statistics, quantisation step, reproducibility, sample-and-hold, ideal option."""
import math

import numpy as np
import pytest

from components.sensor import ForceSensor


def _sensor(**p):
    s = ForceSensor("sensor")
    s.set(p)
    s.setup(0.0, 10.0)
    s.exit_initialization()
    return s


def _samples(s, n, F=0.0, v=0.0, h=1e-3):
    """n new samples (the sensor sampled once at initialisation; steps continue from where the last call ended)."""
    out = np.empty((n, 2))
    k0 = getattr(s, "_test_k", 1)
    for k in range(k0, k0 + n):
        s.F_rod = F
        s.xc_dot = v
        s.do_step(k * h, h)
        out[k - k0] = s.F_meas, s.xc_dot_meas
    s._test_k = k0 + n
    return out


def test_noise_mean_and_std_within_statistical_bounds():
    n = 20000
    s = _sensor(noise_std=3.0, bias=1.5, velocity_noise_std=5e-4, seed=7)
    x = _samples(s, n, F=100.0, v=0.01)
    for col, mean, std in ((0, 101.5, 3.0), (1, 0.01, 5e-4)):
        m, sd = x[:, col].mean(), x[:, col].std(ddof=1)
        assert abs(m - mean) < 5 * std / math.sqrt(n)                       # 5 sigma of the mean estimate
        assert abs(sd / std - 1.0) < 5 * math.sqrt(1.0 / (2 * (n - 1)))     # 5 sigma of the std estimate
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 5 / math.sqrt(n)


def test_quantisation_step_and_range():
    s = _sensor(adc_bits=16, adc_range=2000.0)
    q = 2 * 2000.0 / 2 ** 16
    assert s._q == pytest.approx(q)
    for F in (0.0, 0.01, 0.4 * q, 0.6 * q, 123.456, -987.65):
        y = _samples(s, 1, F=F)[0, 0]
        assert abs(y - F) <= q / 2 + 1e-12
        assert y / q == pytest.approx(round(y / q), abs=1e-9)
    assert _samples(s, 1, F=5000.0)[0, 0] == pytest.approx(2000.0 - q)
    assert _samples(s, 1, F=-5000.0)[0, 0] == pytest.approx(-2000.0)
    ramp = np.array([_samples(s, 1, F=F)[0, 0] for F in np.linspace(0.0, 10 * q, 1001)])
    steps = np.diff(np.unique(ramp))
    assert np.allclose(steps, q)


def test_same_seed_same_bytes_other_seed_differs():
    a = _samples(_sensor(noise_std=2.0, velocity_noise_std=1e-3, adc_bits=16, seed=3), 5000, F=50.0)
    b = _samples(_sensor(noise_std=2.0, velocity_noise_std=1e-3, adc_bits=16, seed=3), 5000, F=50.0)
    c = _samples(_sensor(noise_std=2.0, velocity_noise_std=1e-3, adc_bits=16, seed=4), 5000, F=50.0)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_sample_and_hold_at_the_sample_period():
    s = _sensor(sample_period=2e-3)
    vals = []
    for k in range(8):
        s.F_rod = float(k)
        s.do_step(k * 1e-3, 1e-3)
        vals.append(s.F_meas)
    assert vals == [0.0, 0.0, 2.0, 2.0, 4.0, 4.0, 6.0, 6.0]


def test_ideal_option_measures_the_load_force_and_taps_the_true_values():
    s = _sensor(measure_load_force=True)
    s.F_L, s.F_rod, s.xc_dot = 10.0, 7.0, 0.02
    s.do_step(1e-3, 1e-3)
    assert (s.F_meas, s.F_L_sample, s.F_rod_sample, s.xc_dot_sample) == (10.0, 10.0, 7.0, 0.02)
    s2 = _sensor()
    s2.F_L, s2.F_rod = 10.0, 7.0
    s2.do_step(1e-3, 1e-3)
    assert s2.F_meas == 7.0
