"""Sliding mode force controller of the valve-controlled cylinder (paper Section 3.1, Eqs 19-25).

Error and surface (Eqs 19, 20), with the estimates of the observer:

    e     = F_hat - F_d
    e_dot = (n1 xv_hat - n2 xc_dot - n3 F_hat + n4 + d_hat) - F_d_dot   (Eq 15 evaluated on the estimates)
    s     = c e + e_dot,  c > 0

Derivative of the surface (Eq 22 corrected: s_dot = c e_dot + e_ddot; the paper prints "- e_ddot" and then
expands it with "+"), expanded with Eq 15 (Eq 23 corrected: the term -n2 xc_ddot that the paper drops is
kept):

    s_dot = o1 x_v - o2 xc_dot - o3 F_L + o4 + o5 u - n2 xc_ddot - c F_d_dot - F_d_ddot

    o1 = n1 (c - n3) - n1/tau,  o2 = n2 (c - n3),  o3 = n3 (c - n3),  o4 = n4 (c - n3),  o5 = n1 k_s / tau

Control (Eq 25, plus the optional acceleration term and boundary layer):

    u = -(o1 xv_hat - o2 xc_dot - o3 F_hat + o4 + (c - n3) d_hat - c F_d_dot - F_d_ddot - a n2 xc_ddot + K sw(s)) / o5

with a = `use_acceleration` (0 as in the paper, 1 to feed an acceleration signal into `xc_ddot`), sw(s) =
sgn(s), or sat(s / boundary_layer) when `boundary_layer` > 0, and |u| <= u_max. d_hat is the observer's
optional lumped-disturbance estimate of dF_L/dt (an addition to the paper, 0 when not connected; with a constant
disturbance d in Eq 15, s_dot gains (c - n3) d, which the term cancels). With the nominal model and
exact estimates this gives s_dot = -K sw(s) (tested in tests/test_components_smc.py).

Computation delay (not in the paper; `delay` = 1): the command computed from the samples at t_k is applied from
t_(k+1) on, as on a real controller that outputs each period's result at the next clock tick. The output u is
then the previous period's result (0 in the first period); `delay` = 0 (the default) applies it at once as the
paper's simulations do.

The control law is the method `_control`, shared with the RBF controller (components.rbf_smc), which only
replaces the switching gain K by the network output.
"""
from __future__ import annotations

from cosim.core.errors import ConfigError
from cosim.core.python_component import PythonComponent

from .hydraulics import component_coefficients, declare_hydraulic_parameters


class SlidingModeController(PythonComponent):
    """SMC of Eq 25 (corrected). Inputs: estimates, measured velocity, reference and its derivatives."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        d = self.declare
        d("F_hat", "input", 0.0, unit="N", description="estimated load force (observer)")
        d("xv_hat", "input", 0.0, unit="A", description="estimated spool position (observer)")
        d("xc_dot", "input", 0.0, unit="m/s", description="measured piston velocity")
        d("xc_ddot", "input", 0.0, unit="m/s2", description="piston acceleration (used only if use_acceleration)")
        d("d_hat", "input", 0.0, unit="N/s", description="estimated lumped model error of dF_L/dt (optional)")
        d("F_d", "input", 0.0, unit="N", description="desired force")
        d("F_d_dot", "input", 0.0, unit="N/s", description="first derivative of the desired force")
        d("F_d_ddot", "input", 0.0, unit="N/s2", description="second derivative of the desired force")
        d("c", "parameter", 500.0, unit="1/s", description="sliding surface slope, s = c e + e_dot")
        self._declare_gain()
        d("boundary_layer", "parameter", 0.0, unit="N/s",
          description="boundary layer width on s; 0: pure sgn(s) as in the paper")
        d("use_acceleration", "parameter", 0.0, unit="1",
          description="weight of the n2*xc_ddot term the paper drops from Eq 23 (0 or 1)")
        d("u_max", "parameter", 10.0e-3, unit="A", description="command saturation (valve rated current)")
        d("delay", "parameter", 0.0, unit="1",
          description="computation delay in samples (0 or 1): 1 applies each period's command one period later")
        declare_hydraulic_parameters(self)
        d("u", "output", 0.0, unit="A", description="valve command current")
        d("s", "output", 0.0, unit="N/s", description="sliding variable")
        d("e", "output", 0.0, unit="N", description="force error F_hat - F_d")
        d("e_dot", "output", 0.0, unit="N/s", description="model-based error derivative")

    def _declare_gain(self) -> None:
        self.declare("K", "parameter", 1.0e6, unit="N/s2", description="switching gain")

    # ------------------------------------------------------------------------------------------
    def exit_initialization(self) -> None:
        self.update_coefficients()
        self.u = self.s = self.e = self.e_dot = 0.0
        self._u_next = 0.0

    def update_coefficients(self) -> None:
        n1, n2, n3, n4 = component_coefficients(self)
        c = self.c
        self._n = (n1, n2, n3, n4)
        self._o1 = n1 * (c - n3) - n1 / self.tau
        self._o2 = n2 * (c - n3)
        self._o3 = n3 * (c - n3)
        self._o4 = n4 * (c - n3)
        self._o5 = n1 * self.k_s / self.tau
        self._cn3 = c - n3
        self._inv_o5 = 1.0 / self._o5
        self._phi = self.boundary_layer
        if self.delay not in (0.0, 1.0):
            raise ConfigError(f"component {self.name!r}: parameter delay = {self.delay!r}: the computation delay "
                              "is 0 or 1 samples")

    def law_coefficients(self) -> tuple:
        """(phi, (n1, n2, n3, n4), o1, o2, o3, o4, c - n3, 1 / o5): the constants of the law (Eqs 19-23) that
        update_coefficients derives from the parameters, for the compiled variant's state."""
        return self._phi, self._n, self._o1, self._o2, self._o3, self._o4, self._cn3, self._inv_o5

    def surface(self) -> tuple[float, float, float]:
        """(e, e_dot, s) from the current inputs (Eqs 19, 20 with e_dot from Eq 15)."""
        n1, n2, n3, n4 = self._n
        F = self.F_hat
        e = F - self.F_d
        e_dot = n1 * self.xv_hat - n2 * self.xc_dot - n3 * F + n4 + self.d_hat - self.F_d_dot
        return e, e_dot, self.c * e + e_dot

    def switch(self, s: float) -> float:
        """sgn(s), or sat(s/phi) with a boundary layer."""
        phi = self._phi
        if phi > 0.0:
            x = s / phi
            return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
        return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)

    def equivalent_bracket(self) -> float:
        """The bracket of Eq 25 without the switching term: u_eq = -bracket / o5."""
        return (self._o1 * self.xv_hat - self._o2 * self.xc_dot - self._o3 * self.F_hat + self._o4
                + self._cn3 * self.d_hat - self.c * self.F_d_dot - self.F_d_ddot - self.use_acceleration * self._n[1] * self.xc_ddot)

    def _control(self, gain: float, sw: float) -> float:
        """Eq 25 / Eq 29: u = -(bracket + gain*sw)/o5, saturated."""
        u = -(self.equivalent_bracket() + gain * sw) * self._inv_o5
        um = self.u_max
        return um if u > um else (-um if u < -um else u)

    def _apply(self, u: float) -> None:
        """Output the command now, or (delay = 1) the one computed a period ago."""
        if self.delay:
            self.u, self._u_next = self._u_next, u
        else:
            self.u = u

    def do_step(self, t: float, h: float) -> None:
        e, e_dot, s = self.surface()
        self.e = e
        self.e_dot = e_dot
        self.s = s
        self._apply(self._control(self.K, self.switch(s)))
