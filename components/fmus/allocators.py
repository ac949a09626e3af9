"""What both allocator FMUs share: their ports (one replaces the other in the loop) and their step."""
from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from ..fmukit.variables import inp, out
from ..models.allocation import SOLVED
from .common import AuvSlave

ALLOCATOR_PORTS = (
    inp("tau_c", 0.0, "N.m", "Commanded yaw moment"),
    inp("U", 0.4, "m/s", "Measured surge speed"),
    out("delta_cmd", 0.0, "rad", "Rudder angle command"),
    out("u_bow_cmd", 0.0, "1", "Bow thruster command (normalised)"),
    out("tau_alloc", 0.0, "N.m", "Moment the commands give by the nominal model, B(U) u"),
    out("residual", 0.0, "N.m", "Unallocated moment tau_c - B(U) u"),
    out("solver_status", 1, None, "QP status (piqp: 1 solved, -1 max iterations, -2 primal "
                                  "infeasible, -3 dual infeasible, -8 numerics, -9 unsolved)"),
    out("iterations", 0, None, "QP solver iterations of the last step"),
)


class AllocatorSlave(AuvSlave):
    unsolved = 0  # steps whose QP was not solved: the first is logged, the count at terminate

    def step(self, t: float, h: float) -> None:
        a = self.model.allocate(self.tau_c, self.U, h)
        self.delta_cmd, self.u_bow_cmd, self.tau_alloc, self.residual = (
            a.delta_cmd, a.u_bow_cmd, a.tau_alloc, a.residual)
        self.solver_status, self.iterations = a.status, a.iterations
        if a.status != SOLVED:
            self.unsolved += 1
            if self.unsolved == 1:
                self.log(f"{self.instance_name}: the QP was not solved at t = {t:g} s (piqp status {a.status}, "
                         f"tau_c = {self.tau_c:.6g} N.m); the commands are the solver's last iterate. Later "
                         f"occurrences are counted, not logged", Fmi2Status.warning)

    def terminate(self):
        if self.unsolved:
            self.log(f"{self.instance_name}: the QP was not solved in {self.unsolved} steps", Fmi2Status.warning)
