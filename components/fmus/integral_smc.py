"""Fossen's integral sliding-mode controller FMU (components/models/integral_smc.py)."""
from __future__ import annotations

from ..fmukit.variables import construct, field_names, local, out, parameters_of
from ..models.integral_smc import IntegralSlidingModeController, IntegralSMCParameters
from .common import AuvSlave, nominal_model, nominal_model_variables
from .controllers import CONTROLLER_INPUTS

NOMINAL = ("m33", "N_ur", "N_rr", "N_uud", "b0", "alpha", "delta_max", "u_bow_max")


class IntegralSMC(AuvSlave):
    description = ("Integral sliding-mode heading controller (Fossen 2021, eq. 16.479): tau_c = m33_hat v_r_dot "
                   "+ d33_hat v_r - K_d sigma - K_sigma sat(sigma / phi), sigma = e_dot + 2 lambda e + lambda^2 int e")
    VARIABLES = (
        *parameters_of(IntegralSMCParameters),
        *nominal_model_variables(NOMINAL),
        *CONTROLLER_INPUTS,
        out("tau_c", 0.0, "N.m", "Commanded yaw moment"),
        out("e", 0.0, "rad", "Heading error ssa(psi - psi_d)"),
        out("sigma", 0.0, "rad/s", "Integral sliding variable e_dot + 2 lambda e + lambda^2 int e"),
        local("e_int", 0.0, "rad.s", "Integral of e used this step"),
        local("v_r", 0.0, "rad/s", "Virtual reference rate (sigma = r - v_r)"),
        local("tau_sw", 0.0, "N.m", "Switching control -K_sigma sat(sigma / phi)"),
        local("integrating", True, None, "False while the integral holds (the command saturated)"),
    )

    def make_model(self) -> IntegralSlidingModeController:
        return IntegralSlidingModeController(construct(IntegralSMCParameters, self,
                                                       model=nominal_model(self, NOMINAL)))

    def retune(self, changed: dict[str, float]) -> None:
        self.model.retune(**field_names(IntegralSMCParameters, changed))

    def step(self, t: float, h: float) -> None:
        o = self.model.compute(self.psi, self.r, self.U, self.psi_d, self.psi_d_dot, self.psi_d_ddot, h)
        self.tau_c, self.e, self.sigma = o.tau_c, o.e, o.sigma
        self.e_int, self.v_r, self.tau_sw, self.integrating = o.e_int, o.v_r, o.tau_sw, o.integrating
