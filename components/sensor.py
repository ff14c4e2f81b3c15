"""Force and velocity measurement of the test rig (paper Section 4.2 and Eq A6, corrected).

Eq A6 prints F_sensor = F_L + F_f. With the friction sign convention of Eq 12 (F_f has the sign of xc_dot and
opposes the motion) a load cell in the rod measures the force the cylinder applies to the load,
F_L - F_f (= hydraulic_servo.F_rod). With `measure_load_force` = true the sensor measures F_L itself, which is
what the paper's pure simulations effectively do (friction-free plant, ideal sensing).

Signal chain per sample (the sensor samples its inputs at the start of each step that begins on a sampling
instant t0 + k sample_period, and holds the value in between):

    F_meas = Q(F + bias + noise_std * n1),      xc_dot_meas = xc_dot + velocity_bias + velocity_noise_std * n2

n1, n2 independent standard normal, Q the `adc_bits` A/D converter over [-adc_range, adc_range): mid-tread
rounding to the step q = 2 adc_range / 2^adc_bits and clipping to the converter's codes (adc_bits = 0: no
quantisation). Noise comes from numpy.random.default_rng(seed), created in exit_initialization and drawn in
blocks, so a given seed reproduces every sample byte for byte.

Timing: step the sensor before the plant (Gauss-Seidel order sensor, observer, controller, shank, plant), so that
it samples the plant outputs at t and the observer and controller stepping from t use that sample. For the
evaluation of the run the sensor also outputs the true signals at the sampling instant (`F_L_sample`,
`F_rod_sample`, `xc_dot_sample`): a recorded row then holds the true and the measured force and the reference at
the same instant t (docs/model.md, "Timing").
"""
from __future__ import annotations

import numpy as np

from cosim.core.python_component import PythonComponent

NOISE_BLOCK = 4096


class ForceSensor(PythonComponent):
    """Rod load cell plus piston velocity measurement, with noise, bias, A/D quantisation and sample-and-hold."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("F_rod", "input", 0.0, unit="N", description="force on the load F_L - F_f (hydraulic_servo.F_rod)")
        d("F_L", "input", 0.0, unit="N", description="hydraulic load force (used if measure_load_force)")
        d("xc_dot", "input", 0.0, unit="m/s", description="true piston velocity")
        d("measure_load_force", "parameter", False, description="true: measure F_L (ideal, paper simulations)")
        d("noise_std", "parameter", 0.0, unit="N", description="standard deviation of the force noise")
        d("bias", "parameter", 0.0, unit="N", description="force offset")
        d("adc_bits", "parameter", 0, description="A/D resolution in bits; 0: no quantisation")
        d("adc_range", "parameter", 2000.0, unit="N", description="A/D full scale: [-adc_range, adc_range)")
        d("velocity_noise_std", "parameter", 0.0, unit="m/s", description="standard deviation of the velocity noise")
        d("velocity_bias", "parameter", 0.0, unit="m/s", description="velocity offset")
        d("sample_period", "parameter", 1e-3, unit="s", description="sampling period (controller rate)")
        d("seed", "parameter", 0, description="seed of the noise generator")
        d("F_meas", "output", 0.0, unit="N", description="measured force")
        d("xc_dot_meas", "output", 0.0, unit="m/s", description="measured piston velocity")
        d("F_L_sample", "output", 0.0, unit="N", description="true F_L at the sampling instant (evaluation tap)")
        d("F_rod_sample", "output", 0.0, unit="N", description="true F_rod at the sampling instant (evaluation tap)")
        d("xc_dot_sample", "output", 0.0, unit="m/s", description="true velocity at the sampling instant (tap)")
        self._t0 = 0.0

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._t0 = start_time

    def exit_initialization(self) -> None:
        self._rng = np.random.default_rng(int(self.seed))
        self._noise = self._rng.standard_normal((0, 2)).tolist()
        self._i = 0
        bits = int(self.adc_bits)
        if bits > 0:
            self._q = 2.0 * self.adc_range / 2.0 ** bits
            self._code_min = -(2 ** (bits - 1))
            self._code_max = 2 ** (bits - 1) - 1
        else:
            self._q = 0.0
        self._sample()
        self._k = 1
        self._next = self._t0 + self.sample_period

    def quantise(self, x: float) -> float:
        q = self._q
        if q <= 0.0:
            return x
        code = round(x / q)
        if code > self._code_max:
            code = self._code_max
        elif code < self._code_min:
            code = self._code_min
        return code * q

    def _sample(self) -> None:
        if self._i >= len(self._noise):
            self._noise = self._rng.standard_normal((NOISE_BLOCK, 2)).tolist()
            self._i = 0
        n1, n2 = self._noise[self._i]
        self._i += 1
        self.F_L_sample = self.F_L
        self.F_rod_sample = self.F_rod
        self.xc_dot_sample = self.xc_dot
        F = self.F_L if self.measure_load_force else self.F_rod
        self.F_meas = self.quantise(F + self.bias + self.noise_std * n1)
        self.xc_dot_meas = self.xc_dot + self.velocity_bias + self.velocity_noise_std * n2

    def do_step(self, t: float, h: float) -> None:
        if t >= self._next - 1e-6 * h:
            self._sample()
            self._k += 1
            self._next = self._t0 + self._k * self.sample_period
