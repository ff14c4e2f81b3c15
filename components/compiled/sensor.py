"""The force and velocity sensor (paper Section 4.2, Eq A6 corrected) compiled with numba.

The same signal chain as components.sensor.ForceSensor (its docstring is the reference), per sample:

    F_meas = Q(F + bias + noise_std * n1),      xc_dot_meas = xc_dot + velocity_bias + velocity_noise_std * n2

with F = F_L (measure_load_force) or F_rod, Q the mid-tread A/D converter (round half to even, as Python's
round, clipped to the codes), sample-and-hold at t0 + k sample_period. The noise is the Python sensor's stream:
numpy.random.default_rng(seed) drawn in blocks of 4096 pairs. Here every block the run can need (the stop time is
known at setup) is drawn in exit_initialization into the state array, which the compiled step reads; the state
holds that noise for the whole run (16 bytes per sample: 48 kB for 3 s at 1 kHz).
"""
from __future__ import annotations

import math

import numpy as np
from numba import carray, cfunc, njit

from components.sensor import NOISE_BLOCK, ForceSensor

from .base import STEP_SIGNATURE, CompiledComponent

# state slots
(SIZE, MEASURE_LOAD, NOISE_STD, BIAS, VEL_NOISE_STD, VEL_BIAS, SAMPLE_PERIOD, Q, CODE_MIN, CODE_MAX, T0, K, NEXT,
 CURSOR, CAPACITY, NOISE) = range(16)      # NOISE: the first of 2 * CAPACITY noise values (n1, n2 per sample)
F_ROD, F_L, XC_DOT = range(3)                                                  # inputs
F_MEAS, XC_DOT_MEAS, F_L_SAMPLE, F_ROD_SAMPLE, XC_DOT_SAMPLE = range(5)         # outputs
NOISE_USED_UP = 2


@njit(cache=True)
def quantise(s, x):
    q = s[Q]
    if q <= 0.0:
        return x
    code = np.rint(x / q)
    if code > s[CODE_MAX]:
        code = s[CODE_MAX]
    elif code < s[CODE_MIN]:
        code = s[CODE_MIN]
    return code * q


@njit(cache=True)
def sample(s, i, o):
    """Take one sample of the inputs into the outputs (ForceSensor._sample)."""
    j = int(s[CURSOR])
    if j >= int(s[CAPACITY]):
        return NOISE_USED_UP
    n1 = s[NOISE + 2 * j]
    n2 = s[NOISE + 2 * j + 1]
    s[CURSOR] = j + 1
    o[F_L_SAMPLE] = i[F_L]
    o[F_ROD_SAMPLE] = i[F_ROD]
    o[XC_DOT_SAMPLE] = i[XC_DOT]
    F = i[F_L] if s[MEASURE_LOAD] != 0.0 else i[F_ROD]
    o[F_MEAS] = quantise(s, F + s[BIAS] + s[NOISE_STD] * n1)
    o[XC_DOT_MEAS] = i[XC_DOT] + s[VEL_BIAS] + s[VEL_NOISE_STD] * n2
    return 0


@njit(cache=True)
def step(t, h, s, i, o):
    """ForceSensor.do_step: sample on the sampling instants, hold in between."""
    if t >= s[NEXT] - 1e-6 * h:
        code = sample(s, i, o)
        if code:
            return code
        s[K] += 1.0
        s[NEXT] = s[T0] + s[K] * s[SAMPLE_PERIOD]
    return 0


@cfunc(STEP_SIGNATURE, cache=True)
def kernel(t, h, state, inputs, outputs):
    return step(t, h, carray(state, int(state[SIZE])), carray(inputs, 3), carray(outputs, 5))


class ForceSensorCompiled(CompiledComponent, ForceSensor):
    """ForceSensor with its step compiled (numba): the same numbers, the same noise stream."""

    kernel = kernel
    LIVE = {"measure_load_force": MEASURE_LOAD, "noise_std": NOISE_STD, "bias": BIAS,
            "velocity_noise_std": VEL_NOISE_STD, "velocity_bias": VEL_BIAS, "sample_period": SAMPLE_PERIOD}
    ERRORS = {NOISE_USED_UP: "the sensor noise drawn for the run is used up (more samples than the stop time "
                             "given at setup allows)"}

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._t0 = start_time
        self._stop = stop_time

    def noise(self) -> np.ndarray:
        """The noise pairs (n1, n2) of every sample the run can take, as ForceSensor draws them."""
        rng = np.random.default_rng(int(self.seed))
        span = 0.0 if self._stop is None else self._stop - self._t0
        samples = int(span / self.sample_period * (1.0 + 1e-6)) + 3
        return np.concatenate([rng.standard_normal((NOISE_BLOCK, 2)) for _ in range(math.ceil(samples / NOISE_BLOCK))])

    def exit_initialization(self) -> None:
        noise = self.noise()
        s = np.zeros(NOISE + noise.size)
        for name, slot in self.LIVE.items():
            s[slot] = float(getattr(self, name))
        bits = int(self.adc_bits)
        if bits > 0:
            s[Q] = 2.0 * self.adc_range / 2.0 ** bits
            s[CODE_MIN] = -(2 ** (bits - 1))
            s[CODE_MAX] = 2 ** (bits - 1) - 1
        s[T0] = self._t0
        s[CAPACITY] = len(noise)
        s[NOISE:] = noise.ravel()
        self._install(s, mutable=NOISE)       # the noise never changes during the run
        code = sample(self._state, self._inputs, self._outputs)
        if code:
            raise self.status_error("exit_initialization", code)
        self._state[K] = 1.0
        self._state[NEXT] = self._t0 + self.sample_period
