"""PID heading controller, the paper's baseline (Kp=20, Ki=1.5, Kd=8).

    tau_c = -(Kp e + Ki integral(e) + Kd e_dot),  e = ssa(psi - psi_d),  e_dot = r - psi_d_dot

Anti-windup by conditional integration: the integrator holds while the unclamped demand exceeds the
nominal authority tau_max_hat(U) and the error would drive it further out. The integral state is
also clamped so that its term alone never exceeds tau_max_hat(U).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .parameters import GE0, Retunable, check_ranges, parameter
from .physics import VehicleModel, clip, ssa


@dataclass
class PIDParameters:
    Kp: float = parameter(20.0, "N.m/rad", "Proportional gain (tunable)", tunable=True, **GE0)
    Ki: float = parameter(1.5, "N.m/(rad.s)", "Integral gain (tunable)", tunable=True, **GE0)
    Kd: float = parameter(8.0, "N.m.s/rad", "Derivative gain (on e_dot = r - psi_d_dot; tunable)", tunable=True, **GE0)
    model: VehicleModel = field(default_factory=VehicleModel)  # nominal authority for anti-windup

    def validate(self) -> None:
        check_ranges(self)
        self.model.validate()


@dataclass
class PIDOutput:
    tau_c: float
    e: float
    e_dot: float
    integral: float
    tau_p: float
    tau_i: float
    tau_d: float
    windup_hold: bool


class PIDController(Retunable):
    def __init__(self, params: PIDParameters | None = None):
        self.p = params or PIDParameters()
        self.p.validate()
        self.integral = 0.0  # rad.s

    def compute(self, psi: float, r: float, U: float, psi_d: float, psi_d_dot: float,
                h: float) -> PIDOutput:
        """The demand at the sampling instant; then integrate e over the coming step of length h."""
        p = self.p
        e = ssa(psi - psi_d)
        e_dot = r - psi_d_dot
        tau_p, tau_i, tau_d = -p.Kp * e, -p.Ki * self.integral, -p.Kd * e_dot
        tau_c = tau_p + tau_i + tau_d
        tau_max = p.model.tau_max(U)
        # Integrating e changes tau_c by -Ki e h: hold it when that pushes a saturated demand further.
        hold = abs(tau_c) > tau_max and tau_c * e < 0.0
        if not hold and p.Ki > 0.0:
            limit = tau_max / p.Ki
            self.integral = clip(self.integral + e * h, -limit, limit)
        return PIDOutput(tau_c, e, e_dot, self.integral, tau_p, tau_i, tau_d, hold)
