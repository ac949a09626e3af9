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

from .parameters import GE0, GT0, check_ranges, parameter
from .physics import ParameterError, VehicleModel, clip, sat


RK4_STABLE_RATIO = 2.5  # h / T below RK4's real-axis stability limit of 2.785, with a margin


@dataclass
class PlantParameters:
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    T_delta: float = parameter(0.1, "s", "Rudder servo time constant", **GT0)
    T_bow: float = parameter(0.2, "s", "Bow thruster time constant (spin-up lag)", **GT0)
    T_U: float = parameter(1.0, "s", "Surge speed time constant (U follows U_cmd)", **GT0)
    A_d: float = parameter(1.0, "N.m", "Disturbance amplitude: tau_dist = A_d sin(2 pi t / T_d + phase_d)", **GE0)
    T_d: float = parameter(8.0, "s", "Disturbance period", **GT0)
    phase_d: float = parameter(0.0, "rad", "Disturbance phase")
    h_max: float = parameter(0.005, "s", "Largest internal RK4 step (the step is split evenly)", **GT0)

    def validate(self) -> None:
        self.vehicle.validate()
        check_ranges(self)
        # RK4 is stable on a lag of time constant T while h/T < 2.78: refuse what would diverge.
        for name in ("T_delta", "T_bow", "T_U"):
            T = getattr(self, name)
            if self.h_max > RK4_STABLE_RATIO * T:
                raise ParameterError(name, T, f">= h_max / {RK4_STABLE_RATIO:g} = {self.h_max / RK4_STABLE_RATIO:.3g} s "
                                              f"with h_max = {self.h_max:g} s (the internal RK4 step), or lower h_max")


@dataclass
class PlantState:
    # declared as the initial state's parameters (psi0, ...)
    psi: float = parameter(0.0, "rad", "Initial heading", name="psi0")
    r: float = parameter(0.0, "rad/s", "Initial yaw rate", name="r0")
    U: float = parameter(0.4, "m/s", "Initial surge speed", name="U0", **GE0)
    delta: float = parameter(0.0, "rad", "Initial rudder angle", name="delta0")
    u_bow: float = parameter(0.0, "1", "Initial bow thruster state", name="u_bow0")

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
        check_ranges(x0)
        self.x = list(x0.as_tuple())
        self.t = 0.0
        self._commands = (0.0, 0.0, x0.U)
        self._rates = yaw_rates(self.p)

    def derivatives(self, t: float, x: list[float]) -> tuple[float, ...]:
        """(psi, r, U, delta, u_bow)' at t for the commands held this step (yaw_rates)."""
        v = self.p.vehicle
        delta_cmd, u_bow_cmd, U_cmd = self._commands
        return self._rates(t, *x, sat(delta_cmd, v.delta_max), sat(u_bow_cmd, v.u_bow_max), U_cmd)

    def tau_act(self, x: list[float] | None = None) -> float:
        psi, r, U, delta, u_bow = self.x if x is None else x
        v = self.p.vehicle
        return v.b_rudder(U) * delta + v.b_bow(U) * u_bow

    def step(self, t: float, h: float, delta_cmd: float, u_bow_cmd: float, U_cmd: float) -> None:
        """Advance from t to t + h with the commands held (zero-order hold): classic RK4 on the
        internal step, written out on plain floats (rk4_step's operations in its order: the same
        doubles, at a fraction of the cost of lists; tests/test_plant_fmu.py compares the two)."""
        self._commands = (delta_cmd, u_bow_cmd, U_cmd)
        n = max(1, math.ceil(h / self.p.h_max - 1e-9))
        dt = h / n
        half, sixth = 0.5 * dt, dt / 6.0
        v, f = self.p.vehicle, self._rates
        dc, bc = sat(delta_cmd, v.delta_max), sat(u_bow_cmd, v.u_bow_max)  # held over the step
        x0, x1, x2, x3, x4 = self.x
        for i in range(n):
            ti = t + i * dt
            a0, a1, a2, a3, a4 = f(ti, x0, x1, x2, x3, x4, dc, bc, U_cmd)
            tm = ti + 0.5 * dt
            b0, b1, b2, b3, b4 = f(tm, x0 + half * a0, x1 + half * a1, x2 + half * a2, x3 + half * a3,
                                   x4 + half * a4, dc, bc, U_cmd)
            c0, c1, c2, c3, c4 = f(tm, x0 + half * b0, x1 + half * b1, x2 + half * b2, x3 + half * b3,
                                   x4 + half * b4, dc, bc, U_cmd)
            d0, d1, d2, d3, d4 = f(ti + dt, x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3,
                                   x4 + dt * c4, dc, bc, U_cmd)
            x0 = x0 + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            x1 = x1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            x2 = x2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            x3 = x3 + sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            x4 = x4 + sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        # RK4 can overshoot a saturation by round-off; the mechanical stops cannot.
        self.x = [x0, x1, x2, clip(x3, -v.delta_max, v.delta_max), clip(x4, -v.u_bow_max, v.u_bow_max)]
        self.t = t + h

    def outputs(self) -> dict[str, float]:
        psi, r, U, delta, u_bow = self.x
        v = self.p.vehicle
        b_rudder, b_bow = v.b_rudder(U), v.b_bow(U)
        return {
            "psi": psi, "r": r, "U": U, "delta": delta, "u_bow": u_bow,
            "tau_act": b_rudder * delta + b_bow * u_bow,  # tau_act(), its effectiveness computed once
            "tau_dist": disturbance(self.t, self.p),
            "b_rudder": b_rudder, "b_bow": b_bow,
            "tau_damp": -v.d33(U, r) * r,
        }


def yaw_rates(p: PlantParameters):
    """The state derivative f(t, psi, r, U, delta, u_bow, delta_c, u_bow_c, U_cmd) with the
    parameters bound (delta_c, u_bow_c: the commands already saturated):

        psi' = r
        r'   = (tau_act + tau_dist - d33(U, r) r) / m33
        U'   = (U_cmd - U) / T_U
        delta', u_bow' = actuator_rate(...)

    with tau_act = b_rudder(U) delta + b_bow(U) u_bow, tau_dist = disturbance(t): the functions of
    physics.py and above written out, in their operations' order, because the plant evaluates it
    eight times a step."""
    v = p.vehicle
    m33, N_ur, N_rr, N_uud, b0, alpha = v.m33, v.N_ur, v.N_rr, v.N_uud, v.b0, v.alpha
    drate, brate = v.delta_rate_max, v.u_bow_rate_max
    T_delta, T_bow, T_U, A_d, T_d, phase_d = p.T_delta, p.T_bow, p.T_U, p.A_d, p.T_d, p.phase_d
    two_pi, neg_alpha, neg_N_ur = 2.0 * math.pi, -alpha, -N_ur
    sin, exp = math.sin, math.exp

    def rates(t, psi, r, U, delta, u_bow, delta_c, u_bow_c, U_cmd):
        tau = ((N_uud * U * U) * delta + (b0 * exp(neg_alpha * U * U)) * u_bow   # tau_act
               + A_d * sin(two_pi * t / T_d + phase_d)                           # disturbance
               - (neg_N_ur * U - N_rr * abs(r)) * r)                             # d33(U, r) r
        rd = (delta_c - delta) / T_delta
        bd = (u_bow_c - u_bow) / T_bow
        return (r, tau / m33, (U_cmd - U) / T_U,
                -drate if rd < -drate else (drate if rd > drate else rd),        # sat(rd, drate)
                -brate if bd < -brate else (brate if bd > brate else bd))

    return rates


def rk4_step(f, t: float, x: list[float], h: float) -> list[float]:
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, [xi + 0.5 * h * ki for xi, ki in zip(x, k1)])
    k3 = f(t + 0.5 * h, [xi + 0.5 * h * ki for xi, ki in zip(x, k2)])
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)])
    return [xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
