"""Sliding-mode heading controller (the corrected law of docs/physics-corrections.md, not the paper's eq. 11).

    e     = ssa(psi - psi_d),  e_dot = r - psi_d_dot,  s = e_dot + lambda e
    tau_c = m33_hat (psi_d_ddot - lambda e_dot) + d33_hat(U, r) r  -  K switch(s / phi)

With V = m33 s^2 / 2, V_dot <= -eta |s| outside the boundary layer when K >= Delta_max + eta
(Delta in N.m). K is a constant or scheduled as K_factor * tau_max_hat(U).

Inside the boundary layer the law is a proportional loop on s, and a slow disturbance d leaves a
steady error of about d phi / (K lambda) (docs/robustness.md: at 2 N.m and 0.8 m/s, more than the
1 deg band).

The disturbance observer (observer_bandwidth L > 0) estimates the lumped moment d the nominal model
misses, m33 r_dot = tau + d - d33 r, on the nominal model alone (Chen's nonlinear observer):

    d_hat = z + L m33_hat r,   z_dot = -L z + L (d33_hat r - tau_hat - L m33_hat r)

so that d_hat_dot = L (d - d_hat), and feeds it forward, tau_c = tau_eq - K sat(s/phi) - d_hat.
tau_hat is the moment the controller expects the actuators to give: its own command, clamped to the
nominal authority tau_max_hat(U) and lagged by the nominal actuator lag T_act_hat. Only the part of
d faster than L is left to the boundary layer.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .parameters import GT0, Retunable, check_ranges, parameter
from .physics import ParameterError, VehicleModel, require_positive, sat
from .sliding import SWITCHING as SWITCHING_FUNCTIONS
from .sliding import equivalent_control, sliding_variable, switching_control, tracking_errors
GAIN_SCHEDULES = ("constant", "tau_max")
OBSERVER_BANDWIDTH_MAX = 50.0  # rad/s: 1/(2 h) at the scenarios' 0.01 s step


@dataclass
class SMCParameters:
    lam: float = parameter(1.0, "1/s", "Sliding surface slope: s = e_dot + lambda e (tunable)", name="lambda",
                           tunable=True, **GT0)
    K: float = parameter(3.0, "N.m", "Switching gain when gain_schedule = 'constant' (> 0 then; tunable)",
                         tunable=True)
    K_factor: float = parameter(1.4, "1", "K = K_factor * tau_max_hat(U) when gain_schedule = 'tau_max' "
                                          "(> 0 then; tunable)", tunable=True)
    gain_schedule: str = parameter("tau_max", None, "'constant' (K) or 'tau_max' (K_factor * tau_max_hat(U))")
    phi: float = parameter(0.1, "rad/s", "Boundary layer width (tunable)", tunable=True, **GT0)
    switching: str = parameter("sat", None, "Switching function: 'sign', 'sat' or 'tanh'")
    observer_bandwidth: float = parameter(
        0.0, "rad/s", "Disturbance observer on the nominal model, d_hat_dot = L (d - d_hat), its estimate fed "
                      "forward; 0: none (the paper's law)", min=0.0, max=OBSERVER_BANDWIDTH_MAX)
    T_act_hat: float = parameter(0.15, "s", "Observer: nominal actuator lag of the expected moment", **GT0)
    model: VehicleModel = field(default_factory=VehicleModel)  # the controller's nominal model

    def validate(self) -> None:
        check_ranges(self)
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
    d_hat: float = 0.0   # the observer's disturbance estimate in use this step (N.m)


class SlidingModeController(Retunable):
    def __init__(self, params: SMCParameters | None = None):
        self.p = params or SMCParameters()
        self.p.validate()
        self._switch = SWITCHING_FUNCTIONS[self.p.switching]
        self.z = None        # the observer's state, set at the first step so that d_hat starts at 0
        self.tau_hat = 0.0   # the moment the actuators are expected to give

    def gain(self, U: float) -> float:
        p = self.p
        return p.K if p.gain_schedule == "constant" else p.K_factor * p.model.tau_max(U)

    def compute(self, psi: float, r: float, U: float,
                psi_d: float, psi_d_dot: float, psi_d_ddot: float, h: float = 0.0) -> SMCOutput:
        """The moment for the current measurement; then the observer (if any) advances by h."""
        p = self.p
        e, e_dot = tracking_errors(psi, r, psi_d, psi_d_dot)
        s = sliding_variable(e, e_dot, p.lam)
        tau_eq = equivalent_control(p.model, p.lam, e_dot, psi_d_ddot, U, r)
        K = self.gain(U)
        tau_sw = switching_control(K, self._switch, s, p.phi)
        tau_c, d_hat = tau_eq + tau_sw, 0.0
        if p.observer_bandwidth > 0.0:
            d_hat = self._observe(r, U, h, tau_c)
            tau_c -= d_hat
        return SMCOutput(tau_c, s, e, e_dot, tau_eq, tau_sw, K, d_hat)

    def _observe(self, r: float, U: float, h: float, tau_c: float) -> float:
        """This step's estimate, then the observer advanced by h with this step's command."""
        p, m, L = self.p, self.p.model, self.p.observer_bandwidth
        if self.z is None:
            self.z = -L * m.m33 * r
        tau_max = m.tau_max(U)
        d_hat = sat(self.z + L * m.m33 * r, tau_max)  # more than the authority cannot be cancelled
        command = sat(tau_c - d_hat, tau_max)
        self.tau_hat += (1.0 - math.exp(-h / p.T_act_hat)) * (command - self.tau_hat)
        target = m.d33(U, r) * r - self.tau_hat - L * m.m33 * r   # z_dot = -L z + L target, exact
        self.z = target + (self.z - target) * math.exp(-L * h)
        return d_hat
