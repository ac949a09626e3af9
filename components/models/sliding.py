"""The pieces every sliding-mode heading law is made of, each as the textbook writes it (Fossen
2021, ch. 16; Slotine and Li, ch. 7), so that a new law is its own combination of these and copies
nothing (components/models/smc.py is one):

    e, e_dot = tracking_errors(psi, r, psi_d, psi_d_dot)     e = ssa(psi - psi_d), e_dot = r - psi_d_dot
    s        = sliding_variable(e, e_dot, lam)               s = e_dot + lambda e
    tau_eq   = equivalent_control(model, lam, e_dot, psi_d_ddot, U, r)
                                                             m33_hat (psi_d_ddot - lambda e_dot) + d33_hat r
    tau_sw   = switching_control(K, switch, s, phi)          -K switch(s / phi)

``SWITCHING`` holds the switching functions (sign, the boundary layer's sat, tanh). The names are
the corrected law's (docs/physics-corrections.md); the nominal model is the controller's own.
"""
from __future__ import annotations

import math

from .physics import VehicleModel, sat, ssa

SWITCHING = {
    "sign": lambda x: (x > 0.0) - (x < 0.0),
    "sat": lambda x: sat(x, 1.0),
    "tanh": math.tanh,
}


def tracking_errors(psi: float, r: float, psi_d: float, psi_d_dot: float) -> tuple[float, float]:
    """The heading error, wrapped to [-pi, pi), and its rate."""
    return ssa(psi - psi_d), r - psi_d_dot


def sliding_variable(e: float, e_dot: float, lam: float) -> float:
    """s = e_dot + lambda e: on s = 0 the error decays as exp(-lambda t)."""
    return e_dot + lam * e


def equivalent_control(model: VehicleModel, lam: float, e_dot: float, psi_d_ddot: float, U: float,
                       r: float) -> float:
    """The moment that keeps s_dot = 0 on the nominal model m33 r_dot = tau - d33(U, r) r."""
    return model.m33 * (psi_d_ddot - lam * e_dot) + model.d33(U, r) * r


def switching_control(K: float, switch, s: float, phi: float) -> float:
    """-K switch(s / phi): drives s to the boundary layer |s| <= phi against |Delta| < K."""
    return -K * switch(s / phi)


# --- integral sliding surfaces (Fossen 2021, eq. 16.479) ---------------------------------------
def integral_sliding_variable(e: float, e_dot: float, e_int: float, lam: float) -> float:
    """sigma = e_dot + 2 lambda e + lambda^2 int(e): on sigma = 0 the integral of the error obeys a
    critically damped second-order law with both poles at -lambda, so no steady error remains."""
    return e_dot + 2.0 * lam * e + lam * lam * e_int


def virtual_reference(psi_d_dot: float, psi_d_ddot: float, e: float, e_dot: float, e_int: float,
                      lam: float) -> tuple[float, float]:
    """The virtual reference rate v_r = psi_d_dot - 2 lambda e - lambda^2 int(e) (so that sigma =
    r - v_r) and its derivative v_r_dot = psi_d_ddot - 2 lambda e_dot - lambda^2 e."""
    return (psi_d_dot - 2.0 * lam * e - lam * lam * e_int,
            psi_d_ddot - 2.0 * lam * e_dot - lam * lam * e)
