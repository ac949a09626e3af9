"""The QP control allocator FMU (components/models/allocation.py, piqp)."""
from __future__ import annotations

from ..fmukit.variables import construct, param, parameters_of
from ..models.allocation import AllocatorParameters, QPAllocator
from .allocators import ALLOCATOR_PORTS, AllocatorSlave
from .common import nominal_model, nominal_model_variables

NOMINAL = ("N_uud", "b0", "alpha", "delta_max", "delta_rate_max", "u_bow_max", "u_bow_rate_max")


class Allocator(AllocatorSlave):
    description = ("QP control allocation (piqp) of the yaw moment to rudder and bow thruster: "
                   "min W (B u - tau_c)^2 + u'Qu in normalised commands, amplitude and rate limits, "
                   "speed-dependent B(U)")
    VARIABLES = (
        *parameters_of(AllocatorParameters),
        *nominal_model_variables(NOMINAL),
        param("delta0", 0.0, "rad", "Previous rudder command at the start"),
        param("u_bow0", 0.0, "1", "Previous bow command at the start"),
        *ALLOCATOR_PORTS,
    )

    def make_model(self) -> QPAllocator:
        params = construct(AllocatorParameters, self, model=nominal_model(self, NOMINAL))
        return QPAllocator(params, self.delta0, self.u_bow0)
