"""Yaw physics of the AUV, written once and used by every model that needs it.

The corrected model of ``docs/physics-corrections.md`` (the paper's eqs. 2-6 with its sign and
dimension errors fixed). Small named functions in the style of Fossen's PythonVehicleSimulator.
Sign convention: positive rudder angle and positive bow command both give a positive yaw moment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .parameters import GE0, GT0, LE0, ParameterError, check_ranges, parameter


def ssa(angle: float) -> float:
    """Smallest signed angle: wrap ``angle`` (rad) to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def sat(x: float, limit: float) -> float:
    """Saturate ``x`` to [-limit, limit]."""
    return -limit if x < -limit else (limit if x > limit else x)


def clip(x: float, lower: float, upper: float) -> float:
    return lower if x < lower else (upper if x > upper else x)


def rudder_effectiveness(U: float, N_uud: float) -> float:
    """b_rudder(U) = N_uud U^2 (N.m per rad); N_uud = 0.5 rho L^3 N'_delta (not L^4 as in eq. 5)."""
    return N_uud * U * U


def bow_effectiveness(U: float, b0: float, alpha: float) -> float:
    """b_bow(U) = b0 exp(-alpha U^2) (N.m per unit command): cross-flow kills the tunnel thruster."""
    return b0 * math.exp(-alpha * U * U)


def yaw_damping(U: float, r: float, N_ur: float, N_rr: float) -> float:
    """d33(U, r) = -N_ur U - N_rr |r| (N.m.s), positive for the negative N_ur, N_rr of a stable hull."""
    return -N_ur * U - N_rr * abs(r)


# The hull of the nominal REMUS-100-like vehicle: where m33 and N_uud come from.
I_Z = 20.0             # kg.m2, rigid-body yaw inertia
N_RDOT = -30.0         # kg.m2, added yaw inertia
RHO = 1026.0           # kg/m3, sea water
HULL_LENGTH = 1.8      # m
NPRIME_DELTA = 0.00505  # rudder moment coefficient


def rudder_coefficient(rho: float, L: float, Nprime_delta: float) -> float:
    """N_uud = 0.5 rho L^3 N'_delta (kg/rad)."""
    return 0.5 * rho * L ** 3 * Nprime_delta


@dataclass
class VehicleModel:
    """Yaw-plane vehicle and actuator constants: the nominal REMUS-100-like set of docs/physics-corrections.md.

    The plant uses the true values; each controller and allocator holds its own copy (the nominal
    model), which may differ from the plant's.
    """
    m33: float = parameter(I_Z - N_RDOT, "kg.m2", "yaw inertia with added inertia, I_z - N_rdot", **GT0)  # 20 - (-30)
    N_ur: float = parameter(-7.0, "kg.m", "linear yaw damping coefficient (N_ur U r)", **LE0)
    N_rr: float = parameter(-49.0, "kg.m2", "quadratic (cross-flow) yaw damping coefficient (N_rr |r| r)", **LE0)
    N_uud: float = parameter(rudder_coefficient(RHO, HULL_LENGTH, NPRIME_DELTA), "kg/rad",
                             "rudder effectiveness b_rudder = N_uud U^2", **GE0)  # 15.109
    b0: float = parameter(14.0, "N.m", "bow thruster moment at zero speed", **GE0)  # 20 N at a 0.7 m arm
    alpha: float = parameter(4.0, "s2/m2", "bow thruster decay, b_bow = b0 exp(-alpha U^2)", **GE0)
    delta_max: float = parameter(math.radians(30.0), "rad", "rudder amplitude limit", **GT0)
    delta_rate_max: float = parameter(math.radians(60.0), "rad/s", "rudder rate limit", **GT0)
    u_bow_max: float = parameter(1.0, "1", "bow thruster command limit", **GT0)
    u_bow_rate_max: float = parameter(2.0, "1/s", "bow thruster command rate limit", **GT0)

    def b_rudder(self, U: float) -> float:
        return rudder_effectiveness(U, self.N_uud)

    def b_bow(self, U: float) -> float:
        return bow_effectiveness(U, self.b0, self.alpha)

    def d33(self, U: float, r: float) -> float:
        return yaw_damping(U, r, self.N_ur, self.N_rr)

    def tau_max(self, U: float) -> float:
        """Largest yaw moment both actuators give together at speed U (N.m)."""
        return self.b_rudder(U) * self.delta_max + self.b_bow(U) * self.u_bow_max

    def tau_rate_max(self, U: float) -> float:
        """Fastest slew of that moment the actuators' rate limits allow at speed U (N.m/s)."""
        return self.b_rudder(U) * self.delta_rate_max + self.b_bow(U) * self.u_bow_rate_max

    def validate(self) -> None:
        check_ranges(self)


def bang_bang_time(m33: float, dpsi: float, tau_max: float) -> float:
    """Shortest time to turn by dpsi (rad) from rest to rest with |tau| <= tau_max, no damping."""
    return 2.0 * math.sqrt(m33 * abs(dpsi) / tau_max)


def require_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")


def require_positive(name: str, value: float) -> None:
    require_finite(name, value)
    if value <= 0.0:
        raise ParameterError(name, value, "> 0")


def require_range(name: str, value: float, lower: float = -math.inf, upper: float = math.inf,
                  valid: str | None = None) -> None:
    require_finite(name, value)
    if not lower <= value <= upper:
        raise ParameterError(name, value, valid or f"in [{lower}, {upper}]")

