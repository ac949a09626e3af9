"""Heading and speed reference: profile tables and an optional third-order reference model.

A profile is a text table of breakpoints, ``"t0 v0; t1 v1; ..."`` (times in s, strictly increasing,
pairs separated by ``;`` or new lines, numbers by spaces or a comma), held as steps (``previous``)
or interpolated (``linear``), constant beyond both ends. The same breakpoints can be given as
numbers (``Profile.from_points``), for tools that pass no String parameter to an FMU
(docs/interop.md).

The reference model is Fossen's third-order filter (a first-order low-pass in series with a
mass-spring-damper, all poles at -wn for zeta = 1) with the desired rate and acceleration limited,
so that the demanded manoeuvre stays within the vehicle's authority:

    psi_d''' = wn^3 (psi_r - psi_d) - (2 zeta + 1) wn^2 psi_d' - (2 zeta + 1) wn psi_d''

The planned reference (``reference_model = "planned"``) follows instead the fastest turn the
nominal model allows at the predicted speed, with margins (components/models/planner.py).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from .parameters import GT0, check_ranges, parameter
from .physics import ParameterError, require_positive, sat, ssa
from .planner import PlannedPath, PlannerParameters, actuator_lag, plan

INTERPOLATIONS = ("previous", "linear")
REFERENCE_MODELS = ("filter", "planned")


@dataclass(frozen=True)
class Profile:
    times: tuple[float, ...]
    values: tuple[float, ...]
    interpolation: str = "previous"

    @classmethod
    def parse(cls, text: str, name: str, interpolation: str = "previous", scale: float = 1.0,
              interpolation_name: str = "interpolation") -> "Profile":
        """Parse ``"t0 v0; t1 v1; ..."``; ``name`` and ``interpolation_name`` are the parameters
        named in errors."""
        if interpolation not in INTERPOLATIONS:
            raise ParameterError(interpolation_name, interpolation, f"one of {list(INTERPOLATIONS)}")
        times, values = [], []
        rows = [row.strip() for row in text.replace("\n", ";").split(";") if row.strip()]
        if not rows:
            raise ParameterError(name, text, "at least one 'time value' pair, e.g. '0 30; 30 -60'")
        for k, row in enumerate(rows):
            cells = row.replace(",", " ").split()
            try:
                t, v = (float(c) for c in cells)
            except ValueError:
                raise ParameterError(name, text, f"'time value' pairs separated by ';' "
                                     f"(entry {k + 1}, {row!r}, is not two numbers)") from None
            if not (math.isfinite(t) and math.isfinite(v)):
                raise ParameterError(name, text, f"finite numbers (entry {k + 1}: {row!r})")
            if times and t <= times[-1]:
                raise ParameterError(name, text, f"strictly increasing times (entry {k + 1}: {row!r})")
            times.append(t)
            values.append(v * scale)
        return cls(tuple(times), tuple(values), interpolation)

    @classmethod
    def from_points(cls, points, prefix: str, interpolation: str = "previous", scale: float = 1.0,
                    interpolation_name: str = "interpolation") -> "Profile":
        """The profile of ``points``, ``((t1, v1), ...)``, as the FMU's numeric table
        ``<prefix>_time_k``, ``<prefix>_value_k`` gives it; errors name those parameters."""
        if interpolation not in INTERPOLATIONS:
            raise ParameterError(interpolation_name, interpolation, f"one of {list(INTERPOLATIONS)}")
        if not points:
            raise ParameterError(f"{prefix}_points", 0, "at least 1 breakpoint")
        times, values = [], []
        for k, (t, v) in enumerate(points, 1):
            for name, x in ((f"{prefix}_time_{k}", t), (f"{prefix}_value_{k}", v)):
                if not math.isfinite(x):
                    raise ParameterError(name, x, "a finite number")
            if times and t <= times[-1]:
                raise ParameterError(f"{prefix}_time_{k}", t, f"a time after {prefix}_time_{k - 1} = {times[-1]!r} s "
                                                             "(strictly increasing)")
            times.append(float(t))
            values.append(float(v) * scale)
        return cls(tuple(times), tuple(values), interpolation)

    def __call__(self, t: float) -> tuple[float, float]:
        """Value and slope at time t; a breakpoint counts as reached within 1 ns (round-off)."""
        k = bisect.bisect_right(self.times, t + 1e-9) - 1
        if k < 0:
            return self.values[0], 0.0
        if self.interpolation == "previous" or k == len(self.times) - 1:
            return self.values[k], 0.0
        t0, t1, v0, v1 = self.times[k], self.times[k + 1], self.values[k], self.values[k + 1]
        slope = (v1 - v0) / (t1 - t0)
        return v0 + slope * (t - t0), slope


@dataclass
class ReferenceModelParameters:
    wn: float = parameter(1.0, "rad/s", "Reference model natural frequency", **GT0)
    zeta: float = parameter(1.0, "1", "Reference model relative damping", **GT0)
    rate_max: float = parameter(0.3, "rad/s", "Reference model yaw-rate limit", **GT0)
    accel_max: float = parameter(0.12, "rad/s2", "Reference model yaw-acceleration limit", **GT0)
    h_max: float = 0.001         # s, largest internal integration step (not an FMU parameter)

    def validate(self) -> None:
        check_ranges(self)
        require_positive("h_max", self.h_max)


class ReferenceModel:
    """Third-order reference filter with rate and acceleration saturation."""

    def __init__(self, params: ReferenceModelParameters, psi0: float):
        params.validate()
        self.p = params
        self.x = [psi0, 0.0, 0.0]  # psi_d, psi_d_dot, psi_d_ddot

    def step(self, t: float, h: float, target: float, U_cmd: float,
             psi_measured: float | None = None) -> tuple[float, float, float]:
        """Advance from t by h towards ``target`` (the filter's limits do not follow the speed; the
        measured heading is not read: the planned reference's interface, one for both)."""
        p = self.p
        n = max(1, math.ceil(h / p.h_max - 1e-9))
        dt = h / n
        c1, c2, c3 = p.wn ** 3, (2.0 * p.zeta + 1.0) * p.wn ** 2, (2.0 * p.zeta + 1.0) * p.wn
        x, v, a = self.x
        for _ in range(n):
            error = ssa(target - x)  # turn the short way round
            jerk = c1 * error - c2 * v - c3 * a
            a = sat(a + dt * jerk, p.accel_max)
            v_free = v + dt * a
            v = sat(v_free, p.rate_max)
            if v != v_free:
                a = 0.0  # at the rate limit the acceleration is spent; keep the outputs consistent
            x = x + dt * v
        self.x = [x, v, a]
        return x, v, a


class PlannedReference:
    """A new path is planned whenever the target moves; between, the path is read off its table.

    A target that moves during a turn starts the new path from the current heading at rest (the
    rate steps to zero; the scenarios move the target only at rest).

    With ``governor_gain`` > 0 and the measured heading given, the path's clock is slowed while the
    vehicle lags behind the path by more than the dead band (trajectory time scaling, as in Dahl and
    Nielsen's torque-limited path following): a hull heavier or weaker than its model then follows
    the same path more slowly instead of overshooting its end. The clock only slows within a turn:
    the rate c at which the vehicle keeps up while speeding up measures the share c^2 of the path's
    acceleration it has, and braking then asks the same share. With a clock rate c, the outputs are
    P(tau), c P'(tau) and c^2 P''(tau) + c_dot P'(tau); c = 1 is the open-loop path."""

    def __init__(self, params: PlannerParameters, psi0: float, U0: float):
        params.validate()
        self.p = params
        self.U = U0                                   # the predicted speed
        self.path, self.start, self.target = None, 0.0, psi0
        self.psi = psi0
        self.clock, self.rate = 0.0, 1.0               # path time and clock rate

    def step(self, t: float, h: float, target: float, U_cmd: float,
             psi_measured: float | None = None) -> tuple[float, float, float]:
        p = self.p
        self.U += (U_cmd - self.U) * min(1.0, h / p.T_U_hat)
        if ssa(target - self.target) != 0.0:
            psi_now = self.path.at(self.clock)[0] if self.path else self.psi
            distance = ssa(target - psi_now)  # the short way round
            self.path = PlannedPath(psi_now, distance, plan(distance, p, self.U))
            # the target is new at t + h, the time of this step's outputs: the path starts there
            self.start, self.target = t + h, target
            self.clock, self.rate = 0.0, 1.0
            self.lead = actuator_lag(p, self.U)
        if self.path is None:
            return self.psi, 0.0, 0.0
        rate = self.rate
        if p.governor_gain > 0.0 and psi_measured is not None and self.clock < self.path.end:
            lag = self.path.sign * ssa(self.path.at(self.clock)[0] - psi_measured)  # > 0: behind
            wanted = 1.0 - p.governor_gain * max(0.0, lag - p.governor_deadband)
            wanted = min(1.0, max(p.governor_rate_min, wanted))
            # only slower within a turn: the rate the vehicle could follow while speeding up is
            # the share of the path's acceleration it has, and braking needs the same share (c^2)
            rate += min(0.0, wanted - rate) * min(1.0, h / p.governor_T)
        rate_dot = (rate - self.rate) / h if h > 0.0 else 0.0
        if rate == 1.0:
            self.clock = t + h - self.start  # never slowed: the open-loop path's time, as it always was
        else:
            self.clock += rate * h
        self.rate = rate
        psi, path_rate, _ = self.path.at(self.clock)
        _, _, accel = self.path.at(self.clock + rate * self.lead)  # ahead by the actuators' lag
        return psi, rate * path_rate, rate * rate * accel + rate_dot * path_rate


@dataclass
class ReferenceParameters:
    heading_table_deg: str = parameter("0 30", None, "Desired heading profile, 'time_s heading_deg; ...' with "
                                                     "strictly increasing times")
    speed_table: str = parameter("0 0.4; 40 0.8", None, "Commanded speed profile, 'time_s speed_m/s; ...'")
    # the same profiles as numbers, ((t s, value rad or m/s), ...), used instead of the tables when given
    heading_points: tuple[tuple[float, float], ...] = ()
    speed_points: tuple[tuple[float, float], ...] = ()
    heading_interpolation: str = parameter("previous", None, "'previous' (steps) or 'linear'")
    speed_interpolation: str = parameter("previous", None, "'previous' (steps) or 'linear'")
    use_reference_model: bool = parameter(False, None, "Filter the heading through the reference model")
    reference_model: str = parameter("filter", None, "'filter' or 'planned': the third-order filter, or the "
                                                     "fastest turn of the nominal model at the predicted speed, "
                                                     "planned at each new target (with the margins below)")
    psi0: float = parameter(0.0, "rad", "Where a reference model starts: the vehicle's initial heading (the "
                                        "plant's psi0)")
    model: ReferenceModelParameters | None = None
    planner: PlannerParameters | None = None


class ReferenceGenerator:
    """Outputs psi_d, psi_d_dot, psi_d_ddot (rad, rad/s, rad/s2) and U_cmd (m/s)."""

    def __init__(self, params: ReferenceParameters | None = None):
        self.p = params or ReferenceParameters()
        p = self.p
        deg = math.pi / 180.0
        # heading_points are in rad (the FMU's unit), the text table in deg
        self.heading = (Profile.from_points(p.heading_points, "heading", p.heading_interpolation, 1.0,
                                            "heading_interpolation") if p.heading_points else
                        Profile.parse(p.heading_table_deg, "heading_table_deg", p.heading_interpolation, deg,
                                      "heading_interpolation"))
        self.speed = (Profile.from_points(p.speed_points, "speed", p.speed_interpolation, 1.0, "speed_interpolation")
                      if p.speed_points else
                      Profile.parse(p.speed_table, "speed_table", p.speed_interpolation, 1.0, "speed_interpolation"))
        if min(self.speed.values) < 0.0:
            if p.speed_points:
                k = min(range(len(self.speed.values)), key=lambda i: self.speed.values[i])
                raise ParameterError(f"speed_value_{k + 1}", self.speed.values[k], "a speed >= 0 m/s")
            raise ParameterError("speed_table", p.speed_table, "speeds >= 0 m/s")
        if p.reference_model not in REFERENCE_MODELS:
            raise ParameterError("reference_model", p.reference_model, f"one of {list(REFERENCE_MODELS)}")
        psi0 = p.psi0
        if not p.use_reference_model:
            self.filter = None
        elif p.reference_model == "filter":
            self.filter = ReferenceModel(p.model or ReferenceModelParameters(), psi0)
        else:
            self.filter = PlannedReference(p.planner or PlannerParameters(), psi0, self.speed(0.0)[0])

    def initial(self) -> tuple[float, float, float, float]:
        """The outputs at the start: a reference model starts at rest on psi0, the vehicle's heading."""
        return (self.p.psi0, 0.0, 0.0, self.speed(0.0)[0]) if self.filter is not None else self.at(0.0)

    def at(self, t: float) -> tuple[float, float, float, float]:
        """Reference at time t without the filter (the filter is stateful: use ``step``)."""
        psi, psi_dot = self.heading(t)
        return psi, psi_dot, 0.0, self.speed(t)[0]

    def step(self, t: float, h: float, psi_measured: float | None = None) -> tuple[float, float, float, float]:
        """The reference at t + h, after a step of length h from t; the measured heading is read by
        the planned reference's governor only."""
        if self.filter is None:
            return self.at(t + h)
        target = self.heading(t + h)[0]
        U_cmd = self.speed(t + h)[0]
        return (*self.filter.step(t, h, target, U_cmd, psi_measured), U_cmd)

