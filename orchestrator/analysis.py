"""Metrics of signals as arrays, for any model: integrals, settling, overshoot, rise time, total
variation, time fractions. Plain functions, tested on signals with known answers; the campaign
metrics and the vehicle study build on them."""
from __future__ import annotations

import math

import numpy as np


def integral(t, y) -> float:
    """Trapezoidal integral of y(t)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def settling_time(t, y, final: float, band: float) -> float:
    """Smallest T (from t[0]) with |y - final| <= band for all later samples; inf if never."""
    t, y = np.asarray(t), np.asarray(y)
    outside = np.nonzero(np.abs(y - final) > band)[0]
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return math.inf
    # The crossing between the last sample outside and the first inside, by linear interpolation.
    y0, y1 = abs(y[last] - final) - band, abs(y[last + 1] - final) - band
    frac = y0 / (y0 - y1) if y0 != y1 else 1.0
    return float(t[last] + frac * (t[last + 1] - t[last]) - t[0])


def overshoot(y, initial: float, final: float) -> float:
    """Peak excursion past the final value, in % of the step |final - initial|."""
    step = final - initial
    if step == 0:
        return 0.0
    past = np.sign(step) * (np.asarray(y) - final)
    return float(max(0.0, np.max(past)) / abs(step) * 100.0)


def rise_time(t, y, initial: float, final: float, low: float = 0.1, high: float = 0.9) -> float:
    """Time from 10 % to 90 % of the step (first crossings, interpolated)."""
    t = np.asarray(t)
    progress = (np.asarray(y) - initial) / (final - initial) if final != initial else np.ones(len(t))

    def first_crossing(level):
        k = np.nonzero(progress >= level)[0]
        if len(k) == 0:
            return math.inf
        k = k[0]
        if k == 0:
            return float(t[0])
        p0, p1 = progress[k - 1], progress[k]
        return float(t[k - 1] + (level - p0) / (p1 - p0) * (t[k] - t[k - 1]))

    return first_crossing(high) - first_crossing(low)


def error_integrals(t, e) -> dict[str, float]:
    """IAE (rad.s), ISE (rad2.s), ITAE (rad.s2, time from the window start)."""
    t, e = np.asarray(t), np.asarray(e)
    tau = t - t[0]
    return {"IAE": integral(t, np.abs(e)), "ISE": integral(t, e * e), "ITAE": integral(t, tau * np.abs(e))}


def total_variation(u, limit: float) -> float:
    """Sum of |changes| of a command, in multiples of its limit."""
    return float(np.sum(np.abs(np.diff(np.asarray(u)))) / limit)


def fraction(mask) -> float:
    mask = np.asarray(mask)
    return float(np.count_nonzero(mask) / len(mask)) if len(mask) else 0.0
