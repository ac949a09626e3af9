"""The sliding-mode controller FMU (components/models/smc.py): the paper's law, corrected."""
from __future__ import annotations

from ..fmukit.variables import construct, field_names, local, out, parameters_of
from ..models.smc import SMCParameters, SlidingModeController
from .common import AuvSlave, nominal_model, nominal_model_variables
from .controllers import CONTROLLER_INPUTS

NOMINAL = ("m33", "N_ur", "N_rr", "N_uud", "b0", "alpha", "delta_max", "u_bow_max")


class SMC(AuvSlave):
    description = ("Sliding-mode heading controller (corrected law): "
                   "tau_c = m33_hat (psi_d_ddot - lambda e_dot) + d33_hat r - K switch(s / phi)")
    VARIABLES = (
        *parameters_of(SMCParameters),
        *nominal_model_variables(NOMINAL),
        *CONTROLLER_INPUTS,
        out("tau_c", 0.0, "N.m", "Commanded yaw moment tau_eq + tau_sw"),
        out("s", 0.0, "rad/s", "Sliding variable e_dot + lambda e"),
        out("e", 0.0, "rad", "Heading error ssa(psi - psi_d)"),
        out("tau_eq", 0.0, "N.m", "Equivalent control"),
        out("tau_sw", 0.0, "N.m", "Switching control -K switch(s / phi)"),
        local("e_dot", 0.0, "rad/s", "Heading error rate r - psi_d_dot"),
        local("K_eff", 0.0, "N.m", "Switching gain in use"),
        local("d_hat", 0.0, "N.m", "Disturbance observer's estimate fed forward (0 without it)"),
    )

    def make_model(self) -> SlidingModeController:
        return SlidingModeController(construct(SMCParameters, self, model=nominal_model(self, NOMINAL)))

    def retune(self, changed: dict[str, float]) -> None:
        self.model.retune(**field_names(SMCParameters, changed))

    def step(self, t: float, h: float) -> None:
        o = self.model.compute(self.psi, self.r, self.U, self.psi_d, self.psi_d_dot, self.psi_d_ddot, h)
        self.tau_c, self.s, self.e, self.tau_eq, self.tau_sw = o.tau_c, o.s, o.e, o.tau_eq, o.tau_sw
        self.e_dot, self.K_eff, self.d_hat = o.e_dot, o.K_eff, o.d_hat
