"""Control allocation: split the yaw moment tau_c between rudder and bow thruster.

QP allocator (docs/physics-corrections.md), in commands normalised by their amplitude limits, x = u / u_max:

    minimise   W (B_n x - tau_c)^2 + x' Q x
    subject to max(-1, x_prev - dx_max) <= x <= min(1, x_prev + dx_max)

B_n = [b_rudder(U) delta_max, b_bow(U) u_bow_max] (N.m at full deflection). The box is never empty:
x_prev is clipped into the amplitude box before the rate box is built around it. Solved with piqp.

With ``lag_compensation`` the same QP allocates where the actuators will *be* at the end of the step,
not what they are told: x is then the actuators' positions, boxed by what a first-order lag with a
limited slew rate (the plant's actuators, docs/physics-corrections.md) can reach in h from where
they are, and the command sent is the one that takes the nominal lagged actuator there
(``command_reaching``). The moment then follows tau_c within a step, as fast as the rate limits
allow, instead of one lag (0.1 s rudder, 0.2 s bow) late; the positions are the allocator's own
prediction on its nominal lags (docs/robustness.md, "The lag-compensating allocator").

RudderOnlyAllocator (RudderAllocator.fmu) is the paper's "without CA" baseline: all of tau_c on the rudder.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .parameters import GT0, check_ranges, parameter
from .physics import ParameterError, VehicleModel, clip, sat

STATUS_SOLVED = 1  # piqp's PIQP_SOLVED; the rudder baseline reports it too (closed form)


W_MAX, Q_MIN = 1e8, 1e-6
SOLVED = 1  # piqp's status of a solved problem
np = None  # numpy, imported by the first QPAllocator


@dataclass
class AllocatorParameters:
    # Beyond these ranges the QP is ill-conditioned (piqp stops at its iteration limit).
    W: float = parameter(1000.0, "1/(N.m)2", "Weight of the moment error", min=1e-6, max=W_MAX)
    Q_rudder: float = parameter(1.0, "1", "Weight of the normalised rudder command delta/delta_max",
                                min=Q_MIN, max=1e6)
    Q_bow: float = parameter(1.0, "1", "Weight of the normalised bow command u_bow/u_bow_max", min=Q_MIN, max=1e6)
    lag_compensation: bool = parameter(False, None, "Allocate the actuators' positions at the end of the step, "
                                                    "and command what brings the nominal lagged actuators there")
    T_delta_hat: float = parameter(0.1, "s", "Lag compensation: nominal rudder lag", **GT0)
    T_bow_hat: float = parameter(0.2, "s", "Lag compensation: nominal bow thruster lag", **GT0)
    model: VehicleModel = field(default_factory=VehicleModel)  # the allocator's nominal B(U) and limits

    def validate(self) -> None:
        check_ranges(self)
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


def effectiveness_normalised(model: VehicleModel, U: float) -> tuple[float, float]:
    """B_n(U): the moment of each actuator at full deflection (N.m)."""
    return model.b_rudder(U) * model.delta_max, model.b_bow(U) * model.u_bow_max


def feasible_interval(x_prev: float, dx_max: float) -> tuple[float, float]:
    """Amplitude box [-1, 1] intersected with the rate box around x_prev; never empty."""
    x_prev = clip(x_prev, -1.0, 1.0)
    return max(-1.0, x_prev - dx_max), min(1.0, x_prev + dx_max)


class QPAllocator:
    def __init__(self, params: AllocatorParameters | None = None,
                 delta0: float = 0.0, u_bow0: float = 0.0):
        # numpy and piqp are imported by the QP allocator alone: the other FMUs run without them,
        # and a self-contained FMU bundles only what it imports (components/fmukit/bundle.py).
        global np
        import numpy as np
        import piqp

        self.p = params or AllocatorParameters()
        self.p.validate()
        m = self.p.model
        self.x_prev = (delta0 / m.delta_max, u_bow0 / m.u_bow_max)
        # P is made once and filled in place (piqp wants it Fortran-ordered). c and the bounds are
        # new arrays at every step: reusing them in place corrupted the heap now and then (piqp
        # 0.7 appears to keep a reference to them between calls).
        self._P = np.asfortranarray(np.eye(2))
        self.solver = piqp.DenseSolver()
        self.solver.settings.verbose = False
        # Across B the cost is steep (W |B|^2), along it nearly flat (Q): a loose stop leaves x
        # off along the flat direction. At 1e-12 x agrees with exact enumeration to ~1e-6.
        for name in ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel"):
            setattr(self.solver.settings, name, 1e-12)
        self._set_up = False

    def qp_matrices(self, tau_c: float, b: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """H = 2 (B'WB + Q), f = -2 B'W tau_c, in normalised commands."""
        W, P = self.p.W, self._P
        P[0, 0] = 2.0 * (W * b[0] * b[0] + self.p.Q_rudder)
        P[1, 1] = 2.0 * (W * b[1] * b[1] + self.p.Q_bow)
        P[0, 1] = P[1, 0] = 2.0 * W * b[0] * b[1]
        return P, np.array((-2.0 * W * tau_c * b[0], -2.0 * W * tau_c * b[1]))

    def solve_qp(self, P, c, lower, upper):
        """piqp on the prepared arrays: (x, status, iterations)."""
        if not self._set_up:
            self.solver.setup(P=P, c=c, x_l=lower, x_u=upper)
            self._set_up = True
        else:  # by position (P, c, A, b, G, h_l, h_u, x_l, x_u): pybind11 parses keywords slowly
            self.solver.update(P, c, None, None, None, None, None, lower, upper)
        status = self.solver.solve()
        result = self.solver.result
        return result.x.tolist(), int(status.value), int(result.info.iter)  # floats, not numpy scalars

    def allocate(self, tau_c: float, U: float, h: float) -> Allocation:
        m = self.p.model
        if self.p.lag_compensation:
            return self._allocate_positions(tau_c, U, h)
        lo0, hi0 = feasible_interval(self.x_prev[0], m.delta_rate_max * h / m.delta_max)
        lo1, hi1 = feasible_interval(self.x_prev[1], m.u_bow_rate_max * h / m.u_bow_max)
        lower, upper = np.array((lo0, lo1)), np.array((hi0, hi1))
        b = effectiveness_normalised(m, U)
        x, status, iterations = self.solve_qp(*self.qp_matrices(tau_c, b), lower, upper)
        # Interior-point iterates sit a hair inside or outside a bound: put them on it.
        x0, x1 = clip(x[0], lo0, hi0), clip(x[1], lo1, hi1)
        self.x_prev = (x0, x1)
        tau_alloc = b[0] * x0 + b[1] * x1
        return Allocation(x0 * m.delta_max, x1 * m.u_bow_max, tau_alloc, tau_c - tau_alloc, status, iterations,
                          (lo0, lo1), (hi0, hi1))

    def _allocate_positions(self, tau_c: float, U: float, h: float) -> Allocation:
        m, p = self.p.model, self.p
        # the two actuators written out: this runs every step, and lists of them cost more than the rest
        rudder = (self.x_prev[0], m.delta_rate_max / m.delta_max, p.T_delta_hat, h, math.exp(-h / p.T_delta_hat))
        bow = (self.x_prev[1], m.u_bow_rate_max / m.u_bow_max, p.T_bow_hat, h, math.exp(-h / p.T_bow_hat))
        lo0, hi0 = reachable_interval(*rudder)
        lo1, hi1 = reachable_interval(*bow)
        b = effectiveness_normalised(m, U)
        x, status, iterations = self.solve_qp(*self.qp_matrices(tau_c, b), np.array((lo0, lo1)), np.array((hi0, hi1)))
        a0, a1 = clip(x[0], lo0, hi0), clip(x[1], lo1, hi1)
        self.x_prev = (a0, a1)
        tau_alloc = b[0] * a0 + b[1] * a1
        return Allocation(command_reaching(a0, *rudder) * m.delta_max, command_reaching(a1, *bow) * m.u_bow_max,
                          tau_alloc, tau_c - tau_alloc, status, iterations, (lo0, lo1), (hi0, hi1))


def reachable_interval(x: float, rate: float, lag: float, h: float, decay: float | None = None) -> tuple[float, float]:
    """Where a lagged, rate-limited actuator at x (normalised) can be after h with a command in [-1, 1].

    decay is exp(-h/lag), passed by a caller that needs it twice in a step."""
    decay = math.exp(-h / lag) if decay is None else decay
    return (max(x - rate * h, -1.0 + (1.0 + x) * decay), min(x + rate * h, 1.0 - (1.0 - x) * decay))


def command_reaching(a: float, x: float, rate: float, lag: float, h: float, decay: float | None = None) -> float:
    """The command held over h that takes the actuator x' = sat((c - x)/lag, rate) from x to a (decay as above)."""
    d = abs(a - x)
    sign = 1.0 if a >= x else -1.0
    decay = math.exp(-h / lag) if decay is None else decay
    if d <= lag * rate * (1.0 - decay):  # never at the rate limit: the lag alone, inverted
        return clip(x + sign * d / (1.0 - decay), -1.0, 1.0)
    if d >= rate * h:
        return clip(x + sign * rate * (h + lag), -1.0, 1.0)
    # at the rate limit, then for the last s of the step the lag: d = rate (h - s) + lag rate (1 - exp(-s/lag)).
    # g(s) below falls and is concave; from the root of its second-order expansion, s0, Newton steps past the
    # root once and then converges from above, quadratically (two or three steps to round-off)
    s = min(h, math.sqrt(2.0 * lag * (rate * h - d) / rate))
    for _ in range(8):
        e = math.exp(-s / lag)
        g = rate * (h - s) + lag * rate * (1.0 - e) - d
        slope = rate * (e - 1.0)  # g'(s) < 0
        if slope >= 0.0:
            break
        step = g / slope
        s = min(h, max(0.0, s - step))
        if abs(step) <= 1e-12 * h:  # converged: the next step is at round-off
            break
    return clip(x + sign * rate * (h - s + lag), -1.0, 1.0)


@dataclass
class RudderOnlyParameters:
    model: VehicleModel = field(default_factory=VehicleModel)
    # below U_min the rudder has no authority: no dividing by ~0
    U_min: float = parameter(0.05, "m/s", "Speed floor for dividing by b_rudder(U)", **GT0)

    def validate(self) -> None:
        self.model.validate()
        check_ranges(self)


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

