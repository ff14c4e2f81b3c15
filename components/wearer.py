"""The wearer imposes the ankle motion: a kinematic source in place of the shank FMU (issue 29, gait case).

In walking the limb's motion is set by the wearer, not by the actuator: against a human leg the exoskeleton's
ankle cylinder is a force source on a prescribed motion. This component plays the shank angle phi(t) of the
normal-gait profile (components/reference.py, GaitReference.angle: the same cycle, gain, offset and phase) and the
piston motion it implies through the mounting geometry of Eqs 11, A1-A4 (the shank FMU's, docs/model.md):

    x_c = l(phi) - l_0 - x_c0,     xc_dot = M(phi) phi_dot,     xc_ddot = dM/dphi phi_dot^2 + M phi_ddot

It replaces Eq 10: the wearer supplies whatever torque the motion needs, so the rod force does not change the
motion (an infinitely stiff wearer, the limit of a stiff human impedance). `accel_noise_std` adds white noise
to `xc_ddot_meas` (an accelerometer on the piston, seeded: numpy.random.default_rng(seed)); `xc_ddot` is exact.

Timing: a source without inputs is stepped first, so like the references (components/reference.py) it is a
sampled source: do_step(t, h) outputs the motion at t, what the sensor and the controller sample at t. The plant
holds its input over [t, t + h]; it takes `xc_dot_step`, the mean velocity over the coming step,
(x_c(t + h) - x_c(t)) / h (the motion is prescribed, so it is known): the piston then moves by exactly the
prescribed displacement, where xc_dot(t) held over the step would be off by about xc_ddot h^2 / 2 per step (at the
gait's 3 m/s2 and 1 ms, 1.5 um, i.e. 11 N of load force through the chamber compression).
"""
from __future__ import annotations

import numpy as np

from cosim.core.python_component import PythonComponent

from .reference import GaitCycle, moment_arm


class ImposedAnkleMotion(GaitCycle, PythonComponent):
    """Prescribed shank angle (the gait profile) and the piston motion of the mounting geometry."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.declare_gait()
        d = self.declare
        d("l_0", "parameter", 0.28, unit="m", description="cylinder length at x_c = x_c0 (Eq 11)")
        d("x_c0", "parameter", 0.0, unit="m", description="piston position at l = l_0 (Eq 11)")
        d("accel_noise_std", "parameter", 0.0, unit="m/s2", description="accelerometer noise on xc_ddot_meas")
        d("seed", "parameter", 0, description="seed of the accelerometer noise")
        d("phi", "output", 0.0, unit="rad", description="shank angle")
        d("phi_dot", "output", 0.0, unit="rad/s", description="shank angular velocity")
        d("M", "output", 0.0, unit="m", description="moment arm dl/dphi")
        d("x_c", "output", 0.0, unit="m", description="piston position")
        d("xc_dot", "output", 0.0, unit="m/s", description="piston velocity")
        d("xc_ddot", "output", 0.0, unit="m/s2", description="piston acceleration (exact)")
        d("xc_ddot_meas", "output", 0.0, unit="m/s2", description="piston acceleration with accelerometer noise")
        d("xc_dot_step", "output", 0.0, unit="m/s",
          description="mean piston velocity over the coming step, (x_c(t + h) - x_c(t)) / h: a plant's held input")
        self._t0 = 0.0

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._t0 = start_time

    def exit_initialization(self) -> None:
        self.init_gait()
        self._rng = np.random.default_rng(int(self.seed))
        self._evaluate(self._t0)
        self.xc_dot_step = self.xc_dot

    def position(self, phi: float) -> float:
        """x_c = l(phi) - l_0 - x_c0 (Eqs 11, A3)."""
        return moment_arm(phi, self._l1, self._l2, self._theta)[0] - self.l_0 - self.x_c0

    def _evaluate(self, t: float) -> None:
        phi, dphi, ddphi = self.angle(t)
        _, M, dM, _ = moment_arm(phi, self._l1, self._l2, self._theta)
        self.phi = phi
        self.phi_dot = dphi
        self.M = M
        self.x_c = self.position(phi)
        self.xc_dot = M * dphi
        self.xc_ddot = dM * dphi * dphi + M * ddphi
        noise = self.accel_noise_std * float(self._rng.standard_normal()) if self.accel_noise_std > 0.0 else 0.0
        self.xc_ddot_meas = self.xc_ddot + noise

    def do_step(self, t: float, h: float) -> None:
        self._evaluate(t)
        self.xc_dot_step = (self.position(self.angle(t + h)[0]) - self.x_c) / h
