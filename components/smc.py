"""Sliding-mode heading controller (the corrected law of docs/physics-corrections.md, not the paper's eq. 11).

    e     = ssa(psi - psi_d),  e_dot = r - psi_d_dot,  s = e_dot + lambda e
    tau_c = m33_hat (psi_d_ddot - lambda e_dot) + d33_hat(U, r) r  -  K switch(s / phi)

With V = m33 s^2 / 2, V_dot <= -eta |s| outside the boundary layer when K >= Delta_max + eta
(Delta in N.m). K is a constant or scheduled as K_factor * tau_max_hat(U).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .physics import ParameterError, VehicleModel, require_positive, sat, ssa

SWITCHING_FUNCTIONS = {
    "sign": lambda x: (x > 0.0) - (x < 0.0),
    "sat": lambda x: sat(x, 1.0),
    "tanh": math.tanh,
}
GAIN_SCHEDULES = ("constant", "tau_max")


@dataclass
class SMCParameters:
    lam: float = 1.0                  # 1/s, sliding-surface slope lambda
    K: float = 3.0                    # N.m, switching gain when gain_schedule = "constant"
    K_factor: float = 1.4             # 1, K = K_factor * tau_max_hat(U) when gain_schedule = "tau_max"
    gain_schedule: str = "tau_max"
    phi: float = 0.1                  # rad/s, boundary-layer width
    switching: str = "sat"
    model: VehicleModel = field(default_factory=VehicleModel)  # the controller's nominal model

    def validate(self) -> None:
        require_positive("lambda", self.lam)
        require_positive("phi", self.phi)
        if self.switching not in SWITCHING_FUNCTIONS:
            raise ParameterError("switching", self.switching, f"one of {sorted(SWITCHING_FUNCTIONS)}")
        if self.gain_schedule not in GAIN_SCHEDULES:
            raise ParameterError("gain_schedule", self.gain_schedule, f"one of {list(GAIN_SCHEDULES)}")
        if self.gain_schedule == "constant":
            require_positive("K", self.K)
        else:
            require_positive("K_factor", self.K_factor)
        self.model.validate()


@dataclass
class SMCOutput:
    tau_c: float
    s: float
    e: float
    e_dot: float
    tau_eq: float
    tau_sw: float
    K_eff: float


class SlidingModeController:
    def __init__(self, params: SMCParameters | None = None):
        self.p = params or SMCParameters()
        self.p.validate()
        self._switch = SWITCHING_FUNCTIONS[self.p.switching]

    def gain(self, U: float) -> float:
        p = self.p
        return p.K if p.gain_schedule == "constant" else p.K_factor * p.model.tau_max(U)

    def compute(self, psi: float, r: float, U: float,
                psi_d: float, psi_d_dot: float, psi_d_ddot: float) -> SMCOutput:
        p, m = self.p, self.p.model
        e = ssa(psi - psi_d)
        e_dot = r - psi_d_dot
        s = e_dot + p.lam * e
        tau_eq = m.m33 * (psi_d_ddot - p.lam * e_dot) + m.d33(U, r) * r
        K = self.gain(U)
        tau_sw = -K * self._switch(s / p.phi)
        return SMCOutput(tau_eq + tau_sw, s, e, e_dot, tau_eq, tau_sw, K)
