"""The PID controller FMU (components/models/pid.py): the paper's baseline."""
from __future__ import annotations

from ..fmukit.variables import construct, field_names, local, out, parameters_of
from ..models.pid import PIDController, PIDParameters
from .common import AuvSlave, nominal_model, nominal_model_variables
from .controllers import CONTROLLER_INPUTS

NOMINAL = ("N_uud", "b0", "alpha", "delta_max", "u_bow_max")


class PID(AuvSlave):
    description = ("PID heading controller (paper's baseline): tau_c = -(Kp e + Ki int e + Kd e_dot), "
                   "conditional-integration anti-windup against tau_max_hat(U)")
    VARIABLES = (
        *parameters_of(PIDParameters),
        *nominal_model_variables(NOMINAL),
        *CONTROLLER_INPUTS,
        out("tau_c", 0.0, "N.m", "Commanded yaw moment"),
        out("e", 0.0, "rad", "Heading error ssa(psi - psi_d)"),
        local("integral", 0.0, "rad.s", "Integral of e"),
        local("tau_p", 0.0, "N.m", "Proportional part"),
        local("tau_i", 0.0, "N.m", "Integral part"),
        local("tau_d", 0.0, "N.m", "Derivative part"),
        local("windup_hold", False, None, "True while anti-windup holds the integrator"),
    )

    def make_model(self) -> PIDController:
        return PIDController(construct(PIDParameters, self, model=nominal_model(self, NOMINAL)))

    def retune(self, changed: dict[str, float]) -> None:
        self.model.retune(**field_names(PIDParameters, changed))

    def step(self, t: float, h: float) -> None:
        o = self.model.compute(self.psi, self.r, self.U, self.psi_d, self.psi_d_dot, h)
        self.tau_c, self.e, self.integral = o.tau_c, o.e, o.integral
        self.tau_p, self.tau_i, self.tau_d, self.windup_hold = o.tau_p, o.tau_i, o.tau_d, o.windup_hold
