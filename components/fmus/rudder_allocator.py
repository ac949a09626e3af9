"""The rudder-only allocator FMU (components/models/allocation.py): the paper's SMC without CA."""
from __future__ import annotations

from ..fmukit.variables import construct, param, parameters_of
from ..models.allocation import RudderOnlyAllocator, RudderOnlyParameters
from .allocators import ALLOCATOR_PORTS, AllocatorSlave
from .common import nominal_model, nominal_model_variables

NOMINAL = ("N_uud", "delta_max", "delta_rate_max")


class RudderAllocator(AllocatorSlave):
    description = ("Rudder-only allocation (the paper's SMC without CA): "
                   "delta_cmd = sat(tau_c / b_rudder(U)), rate limited; bow thruster at zero")
    VARIABLES = (
        *nominal_model_variables(NOMINAL),
        *parameters_of(RudderOnlyParameters),
        param("delta0", 0.0, "rad", "Previous rudder command at the start"),
        *ALLOCATOR_PORTS,
    )

    def make_model(self) -> RudderOnlyAllocator:
        return RudderOnlyAllocator(construct(RudderOnlyParameters, self, model=nominal_model(self, NOMINAL)),
                                   self.delta0)
