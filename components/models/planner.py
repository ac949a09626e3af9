"""A planned heading manoeuvre: the fastest rest-to-rest turn of the nominal model, with margins.

At each new target the path is planned once, on the nominal model at the predicted speed
(docs/robustness.md, "A reference at the limit"): the moment, damping included, is
``authority_margin`` x tau_max_hat(U) at most and slews no faster than ``jerk_margin`` x what the
actuators' rate limits allow, b_rudder delta_rate_max + b_bow u_bow_rate_max. The turn is the
bang-bang of that moment: slew to +tau and hold, slew to -tau and hold, then slew back to zero as
the rate dies, the switch time found by bisection so that the path stops on the target. The
nominal damping d33_hat(U, r) r is in the path: it costs rate while turning and helps braking.

The path is tabulated at plan time; the feed-forward acceleration is read ``lead`` seconds ahead,
the nominal actuators' lag, so that the moment arrives when the path needs it.

``jerk_margin_long`` > 0 takes the jerk margin per turn: ``jerk_margin`` for a turn that is all slew,
``jerk_margin_long`` for one that holds the authority. It is off by default (docs/robustness.md,
"Margins per manoeuvre"); the recommended controller takes 0.9 and 0.95.

``disturbance_bound`` > 0 brakes with less than the turn speeds up with: at most tau_max_hat(U)
minus the disturbance moment the design allows for, so that the loop can still brake on time
whichever way the disturbance pushes, while a turn that speeds up short of the path is caught by
the governor. ``disturbance_share_long`` < 1 keeps only that share of it in a turn that holds the
authority, blended like the jerk margin: the reserve is what keeps a short turn's overshoot, and in
a long one the path's own stop past the target is most of it (docs/robustness.md, "The reserve
per manoeuvre"). The recommended controller speeds up with all of the authority and keeps 1 N.m
in the turns that are all slew, none in those that hold the authority.

``stop_past_target`` > 0 stops the path that far past the target, at most ``stop_past_share`` of the
turn, and then brings it back in a second, short turn of the same margins. A settling time counts
from the band's entry: the band bound enters it moving and brakes across it, out to the far edge
(auv_study/bound.py), and a path that stops on the target leaves that far half unused. Stopping
past the target inside the band buys part of it back; the share keeps a small step's overshoot
within its limit. Off by default; the recommended controller stops 0.5 deg and 1 % past.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field

from .parameters import GT0, check_ranges, parameter
from .physics import VehicleModel, bang_bang_time, clip

@dataclass
class PlannerParameters:
    authority_margin: float = parameter(0.9, "1", "planned: share of the authority tau_max_hat(U) the path "
                                                  "demands", min=1e-3, max=1.0)
    jerk_margin: float = parameter(0.6, "1", "planned: share of the actuators' moment slew rate the path demands",
                                   min=1e-3, max=1.0)
    jerk_margin_long: float = parameter(0.0, "1", "planned: the jerk margin of a turn that holds its moment at the "
                                                  "authority (bang-bang time >= 8 slew times), blended from "
                                                  "jerk_margin at 6 or fewer; 0: jerk_margin for every turn",
                                        min=0.0, max=1.0)
    disturbance_bound: float = parameter(0.0, "N.m", "planned: the disturbance moment the design allows for; "
                                                     "braking asks at most tau_max_hat(U) minus it (and no more "
                                                     "than authority_margin of it); 0: brakes as it speeds up",
                                         min=0.0, max=1e6)
    disturbance_share_long: float = parameter(1.0, "1", "planned: share of disturbance_bound kept by a turn that "
                                                        "holds its moment at the authority (bang-bang time >= 8 "
                                                        "slew times), blended from all of it at 6 or fewer; 1: "
                                                        "every turn keeps all of it", min=0.0, max=1.0)
    stop_past_target: float = parameter(0.0, "rad", "planned: the path stops this far past the target, inside the "
                                                     "settling band, and then returns to it; 0: stops on the "
                                                     "target", min=0.0, max=0.1)
    stop_past_share: float = parameter(0.01, "1", "planned: the path stops past the target by at most this share "
                                                  "of the turn", min=0.0, max=0.1)
    T_U_hat: float = parameter(1.0, "s", "planned: nominal surge lag, predicting the speed from U_cmd", **GT0)
    T_delta_hat: float = parameter(0.1, "s", "planned: nominal rudder lag (the feed-forward's lead)", **GT0)
    T_bow_hat: float = parameter(0.2, "s", "planned: nominal bow thruster lag (the feed-forward's lead)", **GT0)
    governor_gain: float = parameter(0.0, "1/rad", "planned: the path's clock slows by this per rad the measured "
                                                   "heading lags behind the path (input psi must be connected); "
                                                   "0: open loop", min=0.0, max=1e3)
    governor_deadband: float = parameter(0.035, "rad", "planned: lag that leaves the clock at full speed (2 deg)",
                                         min=0.0, max=3.2)
    governor_rate_min: float = parameter(0.2, "1", "planned: the slowest clock rate", min=0.01, max=1.0)
    # smooth, so that the clock rate's derivative stays small
    governor_T: float = parameter(0.3, "s", "planned: time constant of the clock rate", **GT0)
    model: VehicleModel = field(default_factory=VehicleModel)  # the nominal model

    def validate(self) -> None:
        check_ranges(self)
        self.model.validate()


PLAN_STEP = 0.01  # s, the path's table step


def turn(switch: float, moment: float, brake: float, slew: float, m: VehicleModel, U: float,
         record: bool = False):
    """Run the bang-bang turn on the nominal model, speeding up with ``moment`` and braking with
    ``brake`` from ``switch`` (s): the heading covered when the rate dies, and the (t, psi, r, accel)
    rows when ``record``."""
    t, x, r, tau, releasing = 0.0, 0.0, 0.0, 0.0, False
    rows = [] if record else None
    for _ in range(200_000):
        # a step ends exactly at the switch, so that the heading covered is continuous in it
        h = min(PLAN_STEP, switch - t) if t < switch else PLAN_STEP
        if h < 1e-12:
            t = switch
            continue
        if t >= switch:
            # release when the rate left is what slewing the moment back to zero removes, with the
            # damping at about half the rate over that slew
            releasing = releasing or (tau < 0.0 and r <= (0.5 * tau * tau / slew
                                                         + m.d33(U, 0.5 * r) * 0.5 * r * -tau / slew) / m.m33)
            want = 0.0 if releasing else -brake
        else:
            want = moment
        tau += clip(want - tau, -slew * h, slew * h)
        accel = (tau - m.d33(U, r) * r) / m.m33
        if record:
            rows.append((t, x, r, accel))  # the state at t and the acceleration over the step
        r_next = r + h * accel
        stop = t >= switch and (r_next <= 0.0 or (releasing and tau == 0.0))
        if stop and r_next <= 0.0:  # at rest within this step
            h_stop = r / -accel if accel < 0.0 else 0.0
            x += r * h_stop + 0.5 * accel * h_stop * h_stop
            t += h_stop
            r_next = 0.0
        else:
            x += h * (r + 0.5 * h * accel)
            t += h
        r = r_next
        if stop:
            break
    if record:
        rows.append((t, x, 0.0, 0.0))
    return x, rows


# A turn shorter than SLEW_ONLY slew times (its bang-bang time over the time the moment takes to
# slew to the authority) is all slew, with no hold at the authority in which the loop can recover
# what the actuators' lag rounds off each corner: it takes jerk_margin. From HOLDING slew times on
# it takes jerk_margin_long (docs/robustness.md, "Margins per manoeuvre"). 6 and 8, not 5 and 7: the
# 20 deg steps at 0.6-0.8 m/s (6.7 slew times) hold the authority only briefly, and taken as
# holding they overshoot 2.0 % with the long margin and no reserve ("The reserve per manoeuvre").
SLEW_ONLY, HOLDING = 6.0, 8.0


def holding_weight(p: PlannerParameters, distance: float, U: float) -> float:
    """0 for a turn by |distance| (rad) at speed U that is all slew, 1 for one that holds the
    authority, linear between: from the nominal model alone."""
    m = p.model
    moment = p.authority_margin * m.tau_max(U)
    slew = m.tau_rate_max(U)
    if moment <= 0.0 or slew <= 0.0:
        return 0.0
    slew_times = bang_bang_time(m.m33, distance, moment) / (moment / slew)
    return min(1.0, max(0.0, (slew_times - SLEW_ONLY) / (HOLDING - SLEW_ONLY)))


def jerk_margin(p: PlannerParameters, distance: float, U: float) -> float:
    """The jerk margin of the turn by |distance| (rad) at speed U, from the nominal model alone."""
    if p.jerk_margin_long <= 0.0:
        return p.jerk_margin
    return p.jerk_margin + holding_weight(p, distance, U) * (p.jerk_margin_long - p.jerk_margin)


# Where the disturbance bound takes (nearly) all of the authority the path still brakes with this
# share of it: slowly, and the loop has what is left; a bound that large is named in the docs.
BRAKE_FLOOR = 0.25


def braking_moment(p: PlannerParameters, U: float, distance: float) -> float:
    """The moment the turn by |distance| (rad) brakes with at speed U: authority_margin x
    tau_max_hat(U), less where it would not leave the turn's disturbance reserve in hand (never
    below BRAKE_FLOOR of the authority)."""
    tau_max = p.model.tau_max(U)
    moment = p.authority_margin * tau_max
    reserve = p.disturbance_bound
    if reserve > 0.0 and p.disturbance_share_long < 1.0:
        reserve *= 1.0 + holding_weight(p, distance, U) * (p.disturbance_share_long - 1.0)
    if reserve <= 0.0:
        return moment
    return min(moment, max(tau_max - reserve, BRAKE_FLOOR * tau_max))


def plan(distance: float, p: PlannerParameters, U: float):
    """The path rows (t, psi, r, accel) of the turn by |distance| (rad) at speed U, from psi = 0: out
    to stop_past_target beyond it (at most stop_past_share of it) and back when that is set."""
    d = abs(distance)
    past = min(p.stop_past_target, p.stop_past_share * d)
    if past <= 0.0:
        return rest_to_rest(d, p, U)
    out, back = rest_to_rest(d + past, p, U), rest_to_rest(past, p, U)
    t_out = out[-1][0]  # at rest past the target: the way back starts there
    return out[:-1] + [(t_out + t, d + past - x, -r, -a) for t, x, r, a in back]


def rest_to_rest(distance: float, p: PlannerParameters, U: float):
    """The rows (t, psi, r, accel) of the fastest rest-to-rest turn by |distance| (rad) at speed U."""
    m = p.model
    moment = p.authority_margin * m.tau_max(U)
    slew = jerk_margin(p, distance, U) * m.tau_rate_max(U)
    d = abs(distance)
    brake = braking_moment(p, U, d)
    if moment <= 0.0 or slew <= 0.0 or d == 0.0:
        return [(0.0, 0.0, 0.0, 0.0)]
    lo, hi = 0.0, 1.0
    while turn(hi, moment, brake, slew, m, U)[0] < d:  # a switch time that goes too far
        lo, hi = hi, 2.0 * hi
        if hi > 1e4:
            break
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if turn(mid, moment, brake, slew, m, U)[0] < d else (lo, mid)
    x, rows = turn(lo, moment, brake, slew, m, U, record=True)
    scale = d / x if x > 0 else 1.0  # the last millimetre of the bisection, spread over the path
    return [(t, psi * scale, r * scale, a * scale) for t, psi, r, a in rows]


class PlannedPath:
    """A planned turn from psi0 by ``distance`` (signed), evaluated at any time since its start."""

    def __init__(self, psi0: float, distance: float, rows):
        self.sign = 1.0 if distance >= 0.0 else -1.0
        self.t = [row[0] for row in rows]
        self.rows = rows
        self.end = self.t[-1]
        self.psi0, self.psi_end = psi0, psi0 + distance

    def at(self, t: float) -> tuple[float, float, float]:
        """psi, rate, acceleration at time t since the start (at rest on the target after the end)."""
        if t >= self.end:
            return self.psi_end, 0.0, 0.0
        k = max(bisect.bisect_right(self.t, t) - 1, 0)
        t0, x0, r0, a0 = self.rows[k]
        t1, x1, r1, a1 = self.rows[k + 1]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
        return (self.psi0 + self.sign * (x0 + w * (x1 - x0)), self.sign * (r0 + w * (r1 - r0)),
                self.sign * (a0 + w * (a1 - a0)))


def actuator_lag(p: PlannerParameters, U: float) -> float:
    """The nominal actuators' lag, weighted by their share of the authority at speed U."""
    m = p.model
    rudder, bow = m.b_rudder(U) * m.delta_max, m.b_bow(U) * m.u_bow_max
    return (rudder * p.T_delta_hat + bow * p.T_bow_hat) / (rudder + bow) if rudder + bow > 0.0 else 0.0
