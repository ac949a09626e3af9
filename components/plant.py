"""Yaw plant: heading, yaw rate, surge lag, and rudder and bow thruster with lag, rate limit, saturation.

    m33 r_dot = tau_act + tau_dist - d33(U, r) r,   psi_dot = r
    tau_act   = b_rudder(U) delta + b_bow(U) u_bow
    tau_dist  = A_d sin(2 pi t / T_d + phase_d)

Each actuator follows its saturated command through a first-order lag whose rate is limited, so its
position never leaves the amplitude box. Integrated with RK4 on an internal step that divides the
communication step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .physics import (ParameterError, VehicleModel, clip, require_finite, require_positive,
                      require_range, sat)


RK4_STABLE_RATIO = 2.5  # h / T below RK4's real-axis stability limit of 2.785, with a margin


@dataclass
class PlantParameters:
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    T_delta: float = 0.1     # s, rudder servo lag
    T_bow: float = 0.2       # s, bow thruster spin-up lag
    T_U: float = 1.0         # s, surge speed lag behind U_cmd
    A_d: float = 1.0         # N.m, disturbance amplitude
    T_d: float = 8.0         # s, disturbance period
    phase_d: float = 0.0     # rad, disturbance phase
    h_max: float = 0.005     # s, largest internal RK4 step

    def validate(self) -> None:
        self.vehicle.validate()
        require_positive("T_delta", self.T_delta)
        require_positive("T_bow", self.T_bow)
        require_positive("T_U", self.T_U)
        require_range("A_d", self.A_d, lower=0.0, valid=">= 0")
        require_positive("T_d", self.T_d)
        require_finite("phase_d", self.phase_d)
        require_positive("h_max", self.h_max)
        # RK4 is stable on a lag of time constant T while h/T < 2.78: refuse what would diverge.
        for name in ("T_delta", "T_bow", "T_U"):
            T = getattr(self, name)
            if self.h_max > RK4_STABLE_RATIO * T:
                raise ParameterError(name, T, f">= h_max / {RK4_STABLE_RATIO:g} = {self.h_max / RK4_STABLE_RATIO:.3g} s "
                                              f"with h_max = {self.h_max:g} s (the internal RK4 step), or lower h_max")


@dataclass
class PlantState:
    psi: float = 0.0      # rad
    r: float = 0.0        # rad/s
    U: float = 0.4        # m/s
    delta: float = 0.0    # rad
    u_bow: float = 0.0    # 1

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.psi, self.r, self.U, self.delta, self.u_bow)


def actuator_rate(position: float, command: float, limit: float, lag: float, rate_max: float) -> float:
    """First-order lag towards the saturated command, with the slew rate limited."""
    return sat((sat(command, limit) - position) / lag, rate_max)


def disturbance(t: float, p: PlantParameters) -> float:
    return p.A_d * math.sin(2.0 * math.pi * t / p.T_d + p.phase_d)


class YawPlant:
    """The plant as a plain Python object: ``step(t, h, delta_cmd, u_bow_cmd, U_cmd)``."""

    def __init__(self, params: PlantParameters | None = None, initial: PlantState | None = None):
        self.p = params or PlantParameters()
        self.p.validate()
        x0 = initial or PlantState()
        v = self.p.vehicle
        if abs(x0.delta) > v.delta_max:
            raise ParameterError("delta0", x0.delta, f"within +-delta_max = +-{v.delta_max:g} rad")
        if abs(x0.u_bow) > v.u_bow_max:
            raise ParameterError("u_bow0", x0.u_bow, f"within +-u_bow_max = +-{v.u_bow_max:g}")
        require_range("U0", x0.U, lower=0.0, valid=">= 0 m/s")
        for name in ("psi0", "r0"):
            require_finite(name, getattr(x0, name.rstrip("0")))
        self.x = list(x0.as_tuple())
        self.t = 0.0
        self._commands = (0.0, 0.0, x0.U)

    def derivatives(self, t: float, x: list[float]) -> tuple[float, ...]:
        psi, r, U, delta, u_bow = x
        p, v = self.p, self.p.vehicle
        delta_cmd, u_bow_cmd, U_cmd = self._commands
        tau = self.tau_act(x) + disturbance(t, p) - v.d33(U, r) * r
        return (
            r,
            tau / v.m33,
            (U_cmd - U) / p.T_U,
            actuator_rate(delta, delta_cmd, v.delta_max, p.T_delta, v.delta_rate_max),
            actuator_rate(u_bow, u_bow_cmd, v.u_bow_max, p.T_bow, v.u_bow_rate_max),
        )

    def tau_act(self, x: list[float] | None = None) -> float:
        psi, r, U, delta, u_bow = self.x if x is None else x
        v = self.p.vehicle
        return v.b_rudder(U) * delta + v.b_bow(U) * u_bow

    def step(self, t: float, h: float, delta_cmd: float, u_bow_cmd: float, U_cmd: float) -> None:
        """Advance from t to t + h with the commands held (zero-order hold)."""
        self._commands = (delta_cmd, u_bow_cmd, U_cmd)
        n = max(1, math.ceil(h / self.p.h_max - 1e-9))
        dt = h / n
        x = self.x
        for i in range(n):
            x = rk4_step(self.derivatives, t + i * dt, x, dt)
        v = self.p.vehicle
        # RK4 can overshoot a saturation by round-off; the mechanical stops cannot.
        x[3] = clip(x[3], -v.delta_max, v.delta_max)
        x[4] = clip(x[4], -v.u_bow_max, v.u_bow_max)
        self.x = x
        self.t = t + h

    def outputs(self) -> dict[str, float]:
        psi, r, U, delta, u_bow = self.x
        v = self.p.vehicle
        return {
            "psi": psi, "r": r, "U": U, "delta": delta, "u_bow": u_bow,
            "tau_act": self.tau_act(), "tau_dist": disturbance(self.t, self.p),
            "b_rudder": v.b_rudder(U), "b_bow": v.b_bow(U),
            "tau_damp": -v.d33(U, r) * r,
        }


def rk4_step(f, t: float, x: list[float], h: float) -> list[float]:
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, [xi + 0.5 * h * ki for xi, ki in zip(x, k1)])
    k3 = f(t + 0.5 * h, [xi + 0.5 * h * ki for xi, ki in zip(x, k2)])
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)])
    return [xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
