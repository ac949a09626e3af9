"""The plant FMU: the AUV's yaw dynamics (components/models/plant.py) with the true model."""
from __future__ import annotations

from ..fmukit.variables import calculated, construct, inp, local, out, param, parameters_of
from ..fmukit.variables import GE0, GT0
from ..models.physics import (HULL_LENGTH, I_Z, N_RDOT, NPRIME_DELTA, RHO, ParameterError, VehicleModel,
                              rudder_coefficient)
from ..models.plant import PlantParameters, PlantState, YawPlant
from .common import AuvSlave

# The vehicle's fields the plant takes as they are; m33 and N_uud it computes from the hull below.
VEHICLE = ("N_ur", "N_rr", "b0", "alpha", "delta_max", "delta_rate_max", "u_bow_max", "u_bow_rate_max")
_V = VehicleModel()


class Plant(AuvSlave):
    description = ("AUV yaw plant (REMUS-100-like): speed-dependent damping and actuator "
                   "effectiveness, rudder and bow thruster with lag, rate limit and saturation, "
                   "surge-speed lag, sinusoidal disturbance; RK4 on an internal step")
    VARIABLES = (
        param("I_z", I_Z, "kg.m2", "Rigid-body yaw moment of inertia"),
        param("N_rdot", N_RDOT, "kg.m2", "Added yaw inertia (negative); m33 = I_z - N_rdot"),
        param("rho", RHO, "kg/m3", "Water density", **GT0),
        param("L", HULL_LENGTH, "m", "Hull length", **GT0),
        param("Nprime_delta", NPRIME_DELTA, "1", "Rudder moment coefficient; N_uud = 0.5 rho L^3 N'_delta", **GE0),
        *parameters_of(VehicleModel, only=VEHICLE, prefix="True model: "),
        *parameters_of(PlantParameters),
        *parameters_of(PlantState),
        calculated("m33", _V.m33, "kg.m2", "Total yaw inertia I_z - N_rdot"),
        calculated("N_uud", _V.N_uud, "kg/rad", "Rudder effectiveness coefficient 0.5 rho L^3 N'_delta"),
        inp("delta_cmd", 0.0, "rad", "Rudder angle command"),
        inp("u_bow_cmd", 0.0, "1", "Bow thruster command"),
        inp("U_cmd", 0.4, "m/s", "Commanded surge speed"),
        out("psi", 0.0, "rad", "Heading (not wrapped: continuous through +-180 deg)"),
        out("r", 0.0, "rad/s", "Yaw rate"),
        out("U", 0.4, "m/s", "Surge speed"),
        out("delta", 0.0, "rad", "Actual rudder angle"),
        out("u_bow", 0.0, "1", "Actual bow thruster state"),
        out("tau_act", 0.0, "N.m", "Actuator yaw moment b_rudder(U) delta + b_bow(U) u_bow"),
        out("tau_dist", 0.0, "N.m", "Disturbance yaw moment"),
        local("b_rudder", 0.0, "N.m/rad", "Rudder effectiveness at the current speed"),
        local("b_bow", 0.0, "N.m", "Bow thruster effectiveness at the current speed"),
        local("tau_damp", 0.0, "N.m", "Damping moment -d33(U, r) r"),
    )

    def make_model(self) -> YawPlant:
        self.m33 = self.I_z - self.N_rdot
        if not self.m33 > 0.0:
            raise ParameterError("m33", self.m33, "> 0 (m33 = I_z - N_rdot; N_rdot is negative)")
        self.N_uud = rudder_coefficient(self.rho, self.L, self.Nprime_delta)
        vehicle = construct(VehicleModel, self, only=VEHICLE, m33=self.m33, N_uud=self.N_uud)
        plant = YawPlant(construct(PlantParameters, self, vehicle=vehicle), construct(PlantState, self))
        self.publish(plant.outputs())
        return plant

    def step(self, t: float, h: float) -> None:
        self.model.step(t, h, self.delta_cmd, self.u_bow_cmd, self.U_cmd)
        self.publish(self.model.outputs())
