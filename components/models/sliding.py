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

