"""Control allocation: split the yaw moment tau_c between rudder and bow thruster.

QP allocator (physics.md), in commands normalised by their amplitude limits, x = u / u_max:

    minimise   W (B_n x - tau_c)^2 + x' Q x
    subject to max(-1, x_prev - dx_max) <= x <= min(1, x_prev + dx_max)

B_n = [b_rudder(U) delta_max, b_bow(U) u_bow_max] (N.m at full deflection). The box is never empty:
x_prev is clipped into the amplitude box before the rate box is built around it. Solved with piqp.

RudderOnlyAllocator (RudderAllocator.fmu) is the paper's "without CA" baseline: all of tau_c on the rudder.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .physics import ParameterError, VehicleModel, clip, require_positive, sat

STATUS_SOLVED = 1  # piqp's PIQP_SOLVED; the rudder baseline reports it too (closed form)


@dataclass
class AllocatorParameters:
    W: float = 1000.0          # 1/(N.m)^2 ... weight of the moment error
    Q_rudder: float = 1.0      # weight of the normalised rudder command
    Q_bow: float = 1.0         # weight of the normalised bow command
    model: VehicleModel = field(default_factory=VehicleModel)  # the allocator's nominal B(U) and limits

    def validate(self) -> None:
        require_positive("W", self.W)
        require_positive("Q_rudder", self.Q_rudder)
        require_positive("Q_bow", self.Q_bow)
        self.model.validate()


@dataclass
class Allocation:
    delta_cmd: float
    u_bow_cmd: float
    tau_alloc: float
    residual: float
    status: int
    iterations: int
    lower: tuple[float, float]   # normalised bounds the solution had to respect
    upper: tuple[float, float]


def effectiveness_normalised(model: VehicleModel, U: float) -> np.ndarray:
    return np.array([model.b_rudder(U) * model.delta_max, model.b_bow(U) * model.u_bow_max])


def feasible_box(x_prev: np.ndarray, dx_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude box [-1, 1] intersected with the rate box around x_prev; never empty."""
    x_prev = np.clip(x_prev, -1.0, 1.0)
    return np.maximum(-1.0, x_prev - dx_max), np.minimum(1.0, x_prev + dx_max)


class QPAllocator:
    def __init__(self, params: AllocatorParameters | None = None,
                 delta0: float = 0.0, u_bow0: float = 0.0):
        import piqp  # imported here so that the rest of the package works without it

        self.p = params or AllocatorParameters()
        self.p.validate()
        m = self.p.model
        self.u_max = np.array([m.delta_max, m.u_bow_max])
        self.rate_max = np.array([m.delta_rate_max, m.u_bow_rate_max])
        self.x_prev = np.array([delta0, u_bow0]) / self.u_max
        self.Q = np.diag([self.p.Q_rudder, self.p.Q_bow])
        self._P = np.asfortranarray(np.eye(2))
        self.solver = piqp.DenseSolver()
        self.solver.settings.verbose = False
        # Across B the cost is steep (W |B|^2), along it nearly flat (Q): a loose stop leaves x
        # off along the flat direction. At 1e-12 x agrees with exact enumeration to ~1e-6.
        for name in ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"):
            setattr(self.solver.settings, name, 1e-12)
        self._piqp = piqp
        self._set_up = False

    def qp_matrices(self, tau_c: float, U: float) -> tuple[np.ndarray, np.ndarray]:
        """H = 2 (B'WB + Q), f = -2 B'W tau_c, in normalised commands."""
        B = effectiveness_normalised(self.p.model, U)
        P = self._P
        P[:, :] = 2.0 * self.p.W * np.outer(B, B) + 2.0 * self.Q
        return P, -2.0 * self.p.W * tau_c * B

    def allocate(self, tau_c: float, U: float, h: float) -> Allocation:
        lower, upper = feasible_box(self.x_prev, self.rate_max * h / self.u_max)
        P, c = self.qp_matrices(tau_c, U)
        if not self._set_up:
            self.solver.setup(P=P, c=c, x_l=lower, x_u=upper)
            self._set_up = True
        else:
            self.solver.update(P=P, c=c, x_l=lower, x_u=upper)
        status = self.solver.solve()
        x = np.clip(np.asarray(self.solver.result.x), lower, upper)
        info = self.solver.result.info
        self.x_prev = x
        B = effectiveness_normalised(self.p.model, U)
        tau_alloc = float(B @ x)
        u = x * self.u_max
        return Allocation(float(u[0]), float(u[1]), tau_alloc, tau_c - tau_alloc,
                          int(status.value), int(info.iter), tuple(lower), tuple(upper))


@dataclass
class RudderOnlyParameters:
    model: VehicleModel = field(default_factory=VehicleModel)
    U_min: float = 0.05   # m/s, below this the rudder has no authority; avoid dividing by ~0

    def validate(self) -> None:
        self.model.validate()
        require_positive("U_min", self.U_min)


class RudderOnlyAllocator:
    """delta_cmd = sat(tau_c / b_rudder(U)), rate limited; the bow thruster stays at zero."""

    def __init__(self, params: RudderOnlyParameters | None = None, delta0: float = 0.0):
        self.p = params or RudderOnlyParameters()
        self.p.validate()
        m = self.p.model
        if abs(delta0) > m.delta_max:
            raise ParameterError("delta0", delta0, f"within +-delta_max = +-{m.delta_max:g} rad")
        self.delta_prev = delta0

    def allocate(self, tau_c: float, U: float, h: float) -> Allocation:
        m = self.p.model
        b = m.b_rudder(max(U, self.p.U_min))
        step = m.delta_rate_max * h
        prev = self.delta_prev
        lower, upper = max(-m.delta_max, prev - step), min(m.delta_max, prev + step)
        delta = clip(sat(tau_c / b, m.delta_max), lower, upper)
        self.delta_prev = delta
        tau_alloc = m.b_rudder(U) * delta
        return Allocation(delta, 0.0, tau_alloc, tau_c - tau_alloc, STATUS_SOLVED, 0,
                          (lower / m.delta_max, 0.0), (upper / m.delta_max, 0.0))

