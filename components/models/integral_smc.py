"""Fossen's integral sliding-mode heading controller (Fossen 2021, eq. 16.479; the ``integralSMC``
autopilot of PythonVehicleSimulator's REMUS 100), for a yaw-moment output:

    e = ssa(psi - psi_d),  e_dot = r - psi_d_dot,  e_int = int(e) dt
    sigma   = e_dot + 2 lambda e + lambda^2 e_int
    v_r     = psi_d_dot  - 2 lambda e     - lambda^2 e_int          (sigma = r - v_r)
    v_r_dot = psi_d_ddot - 2 lambda e_dot - lambda^2 e
    tau_c   = m33_hat v_r_dot + d33_hat(U, r) v_r - K_d sigma - K_sigma sat(sigma / phi)

Fossen writes it for Nomoto's model T r_dot + r = K delta and outputs the rudder angle; on this
loop's nominal model m33 r_dot + d33(U, r) r = tau (T = m33/d33, K = 1/d33) the same law gives the
moment the allocator splits. With an unmodelled moment Delta, m33 sigma_dot = -(d33 + K_d) sigma -
K_sigma sat(sigma/phi) + Delta: sigma reaches the boundary layer when K_sigma > |Delta|, and the
integral removes the steady error a constant Delta leaves inside it.

One addition to the textbook's law: the integrator holds while the command exceeds the nominal
authority tau_max_hat(U) and the error would drive it further (conditional integration, as the PID
baseline's), so that a large step does not wind it up while the actuators are saturated.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .parameters import GT0, Retunable, check_ranges, parameter
from .physics import VehicleModel
from .sliding import SWITCHING, integral_sliding_variable, switching_control, tracking_errors, virtual_reference


@dataclass
class IntegralSMCParameters:
    lam: float = parameter(1.0, "1/s", "Bandwidth of the integral sliding surface sigma = e_dot + 2 lambda e + "
                                       "lambda^2 int e (tunable)", name="lambda", tunable=True, **GT0)
    K_d: float = parameter(40.0, "N.m.s/rad", "Linear gain on sigma (tunable)", tunable=True, min=0.0)
    K_sigma: float = parameter(3.0, "N.m", "Switching gain: larger than the unmodelled moment (tunable)",
                               tunable=True, min=0.0)
    phi: float = parameter(0.1, "rad/s", "Boundary layer width of sigma (tunable)", tunable=True, **GT0)
    model: VehicleModel = field(default_factory=VehicleModel)  # the controller's nominal model

    def validate(self) -> None:
        check_ranges(self)
        self.model.validate()


@dataclass
class IntegralSMCOutput:
    tau_c: float
    sigma: float
    e: float
    e_int: float
    v_r: float
    tau_sw: float
    integrating: bool


class IntegralSlidingModeController(Retunable):
    def __init__(self, params: IntegralSMCParameters | None = None):
        self.p = params or IntegralSMCParameters()
        self.p.validate()
        self.e_int = 0.0  # rad.s

    def compute(self, psi: float, r: float, U: float, psi_d: float, psi_d_dot: float, psi_d_ddot: float,
                h: float) -> IntegralSMCOutput:
        """The moment for the current measurement; then the error's integral advances by h."""
        p, m = self.p, self.p.model
        e, e_dot = tracking_errors(psi, r, psi_d, psi_d_dot)
        sigma = integral_sliding_variable(e, e_dot, self.e_int, p.lam)
        v_r, v_r_dot = virtual_reference(psi_d_dot, psi_d_ddot, e, e_dot, self.e_int, p.lam)
        tau_sw = switching_control(p.K_sigma, SWITCHING["sat"], sigma, p.phi)
        tau_c = m.m33 * v_r_dot + m.d33(U, r) * v_r - p.K_d * sigma + tau_sw
        # e > 0 lowers tau_c through the integral: hold it where that would deepen a saturation
        saturated = abs(tau_c) > m.tau_max(U) and (tau_c > 0.0) == (e < 0.0)
        e_int = self.e_int
        if not saturated:
            self.e_int += h * e  # Euler, as Fossen's
        return IntegralSMCOutput(tau_c, sigma, e, e_int, v_r, tau_sw, not saturated)
