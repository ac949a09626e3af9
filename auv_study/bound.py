"""The physical limit of a heading step: the shortest time after which the vehicle can stay within
the band around the new heading, under the plant's real limits (docs/robustness.md, "The bound").

A free-final-time optimal control problem, solved with CasADi and IPOPT by direct multiple
shooting (RK4 on each interval):

    minimise T
    psi' = r,   m33 r' = b_r(U) delta + b_b(U) u - d33(U, r) r + tau_d(t),   delta' = v_d,   u' = v_u
    |v_d| <= delta_rate_max,  (-delta_max - delta)/T_delta <= v_d <= (delta_max - delta)/T_delta
    |v_u| <= u_bow_rate_max,  (-u_bow_max - u)/T_bow <= v_u <= (u_bow_max - u)/T_bow
    at t = 0: at rest, actuators at zero;   for T <= t <= T + H: |psi - step| <= band

The actuators' rate v is the control: a first-order lag towards a saturated command, with its
slew rate limited, can move at any rate inside those bounds and no other (physics of
components/models/plant.py). The band must hold over a horizon H after T; without disturbance the path
must end H later at rest (r = 0) with zero actuator moment, so that it can stay in the band for
ever; with the disturbance, H is one disturbance period. The band is checked at the nodes and
half-way through each interval of the hold. |r| in d33 is smoothed as sqrt(r^2 + 1e-8).

``stop_on_target`` is the bound of a controller that stops on its target (no overshoot, at rest
on it): the same problem with the heading never past the target (at the nodes and half-way
between them) and, at the end of the hold, on the target at rest. The band bound may enter the
band while still moving and brake inside it; this one may not use the band's far half.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from components.models.physics import VehicleModel, bang_bang_time
from components.models.plant import PlantParameters


@dataclass
class Bound:
    time_s: float                 # the bound: the shortest settling time
    step_rad: float
    speed: float
    band_rad: float
    hold_s: float                 # the horizon H over which the band is kept after time_s
    bang_bang_s: float            # 2 sqrt(m33 step / tau_max): no damping, instant actuators
    status: str
    stop_on_target: bool = False  # the bound of a controller that never passes the target
    t: list = field(default_factory=list)
    psi: list = field(default_factory=list)


def require_optimiser() -> None:
    """CasADi (with IPOPT) comes with the [study] extra: named when it is missing."""
    from orchestrator.extras import require
    require("the physical limit of a heading step (CasADi's optimal control)", "study", "casadi")


def minimum_settling_time(step_rad: float, speed: float, band_rad: float = math.radians(1.0),
                          vehicle: VehicleModel | None = None, plant: PlantParameters | None = None,
                          disturbance: bool = False, disturbance_time0: float = 0.0,
                          intervals: int = 120, hold_intervals: int = 120, hold_s: float | None = None,
                          stop_on_target: bool = False) -> Bound:
    """The bound for a heading step of ``step_rad`` at constant ``speed`` (m/s); ``stop_on_target``:
    never past the target, at rest on it at the end of the hold."""
    require_optimiser()
    import casadi as ca

    v = vehicle or VehicleModel()
    p = plant or PlantParameters(vehicle=v)
    step = abs(step_rad)
    b_r, b_b = v.b_rudder(speed), v.b_bow(speed)
    tau_max = v.tau_max(speed)
    bb = bang_bang_time(v.m33, step, tau_max) if tau_max > 0 else math.inf
    if hold_s is None:
        hold_s = p.T_d if disturbance else max(2.0, bb)

    opti = ca.Opti()
    T = opti.variable()
    n1, n2 = intervals, hold_intervals
    X = opti.variable(4, n1 + n2 + 1)      # psi, r, delta, u at the nodes
    W = opti.variable(2, n1 + n2)          # actuator rates on the intervals

    def f(x, w, t):
        r, delta, u = x[1], x[2], x[3]
        damping = (-v.N_ur * speed - v.N_rr * ca.sqrt(r * r + 1e-8)) * r
        tau_d = p.A_d * ca.sin(2 * math.pi * (t + disturbance_time0) / p.T_d + p.phase_d) if disturbance else 0
        return ca.vertcat(r, (b_r * delta + b_b * u - damping + tau_d) / v.m33, w[0], w[1])

    def rk4(x, w, t, h):
        k1 = f(x, w, t)
        k2 = f(x + h / 2 * k1, w, t + h / 2)
        k3 = f(x + h / 2 * k2, w, t + h / 2)
        k4 = f(x + h * k3, w, t + h)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    h1, h2 = T / n1, hold_s / n2
    for k in range(n1 + n2):
        h = h1 if k < n1 else h2
        t = k * h1 if k < n1 else T + (k - n1) * h2
        opti.subject_to(X[:, k + 1] == rk4(X[:, k], W[:, k], t, h))
        delta, u = X[2, k], X[3, k]
        opti.subject_to(opti.bounded(-v.delta_rate_max, W[0, k], v.delta_rate_max))
        opti.subject_to(opti.bounded(-v.u_bow_rate_max, W[1, k], v.u_bow_rate_max))
        opti.subject_to(W[0, k] <= (v.delta_max - delta) / p.T_delta)
        opti.subject_to(W[0, k] >= (-v.delta_max - delta) / p.T_delta)
        opti.subject_to(W[1, k] <= (v.u_bow_max - u) / p.T_bow)
        opti.subject_to(W[1, k] >= (-v.u_bow_max - u) / p.T_bow)
    # The mechanical stops: the lag bounds hold at the nodes only, an interval longer than the lag
    # could carry an actuator past its stop in between.
    opti.subject_to(opti.bounded(-v.delta_max, X[2, :], v.delta_max))
    opti.subject_to(opti.bounded(-v.u_bow_max, X[3, :], v.u_bow_max))
    opti.subject_to(X[:, 0] == 0)
    for k in range(n1, n1 + n2 + 1):
        opti.subject_to(opti.bounded(step - band_rad, X[0, k], step + band_rad))
        if k < n1 + n2:  # and half-way through each interval: no excursion out and back between nodes
            mid = rk4(X[:, k], W[:, k], T + (k - n1) * h2, h2 / 2)
            opti.subject_to(opti.bounded(step - band_rad, mid[0], step + band_rad))
    if not disturbance:  # at rest at the end, with no moment: it can stay for ever
        opti.subject_to(X[1, -1] == 0)
        opti.subject_to(b_r * X[2, -1] + b_b * X[3, -1] == 0)
    if stop_on_target:
        for k in range(n1 + n2):
            t = k * h1 if k < n1 else T + (k - n1) * h2
            mid = rk4(X[:, k], W[:, k], t, (h1 if k < n1 else h2) / 2)
            opti.subject_to(X[0, k + 1] <= step)
            opti.subject_to(mid[0] <= step)
        opti.subject_to(X[0, -1] == step)  # on the target, at rest, at the end of the hold
        opti.subject_to(X[1, -1] == 0)
    opti.subject_to(opti.bounded(0.05, T, 1000.0))

    guess = max(1.2 * bb, 1.0) if math.isfinite(bb) else 30.0
    opti.set_initial(T, guess)
    ramp = [min(1.0, k / n1) * step for k in range(n1 + n2 + 1)]
    opti.set_initial(X[0, :], ramp)
    opti.minimize(T)
    opti.solver("ipopt", {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                          "ipopt.max_iter": 3000, "ipopt.tol": 1e-9})
    try:
        sol = opti.solve()
        status = "solved"
        value = sol.value
    except RuntimeError as err:
        status = f"not solved: {err}"
        value = opti.debug.value
    t_end = float(value(T))
    times = [k * t_end / n1 for k in range(n1)] + [t_end + k * hold_s / n2 for k in range(n2 + 1)]
    return Bound(time_s=t_end if status == "solved" else math.nan, step_rad=step, speed=speed, band_rad=band_rad,
                 hold_s=hold_s, bang_bang_s=bb, status=status, stop_on_target=stop_on_target, t=times,
                 psi=[float(x) for x in value(X[0, :]).ravel()])
