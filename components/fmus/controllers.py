"""The heading controllers' interface: the inputs every controller FMU takes, so that one replaces
another in the loop (SMC, PID, IntegralSMC)."""
from __future__ import annotations

from ..fmukit.variables import inp

CONTROLLER_INPUTS = (
    inp("psi", 0.0, "rad", "Measured heading"),
    inp("r", 0.0, "rad/s", "Measured yaw rate"),
    inp("U", 0.4, "m/s", "Measured surge speed"),
    inp("psi_d", 0.0, "rad", "Desired heading"),
    inp("psi_d_dot", 0.0, "rad/s", "Desired yaw rate"),
    inp("psi_d_ddot", 0.0, "rad/s2", "Desired yaw acceleration"),
)
