"""Metrics of signals as arrays, for any model: integrals, settling (with a hold), steady ripple,
overshoot, rise time, total variation, time fractions. Plain functions, tested on signals with known
answers; the campaign metrics and the vehicle study build on them."""
from __future__ import annotations

import math

import numpy as np


def integral(t, y) -> float:
    """Trapezoidal integral of y(t)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


DEFAULT_HOLD_S = 5.0  # s: how long a signal must stay in its band, after the entry, to count as settled


def settling_time(t, y, final: float, band: float, hold: float = DEFAULT_HOLD_S) -> float:
    """Time from t[0] to the last entry into |y - final| <= band; inf ("never") unless y then stays in
    the band to the end of the window *and* the window leaves at least ``hold`` (s) after the entry.

    Without the hold, a ripple wider than the band that happens to be inside it at the window's end
    would count as settled a moment before the end; with it, settling is a claim the window can show.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(t) == 0:
        return math.inf
    outside = np.nonzero(~(np.abs(y - final) <= band))[0]  # a NaN sample is outside
    if len(outside) == 0:
        entry = float(t[0])
    else:
        last = outside[-1]
        if last == len(t) - 1:
            return math.inf
        # The crossing between the last sample outside and the first inside, by linear interpolation.
        y0, y1 = abs(y[last] - final) - band, abs(y[last + 1] - final) - band
        frac = y0 / (y0 - y1) if math.isfinite(y0) and y0 != y1 else 1.0
        entry = float(t[last] + frac * (t[last + 1] - t[last]))
    if t[-1] - entry < hold - 1e-9:
        return math.inf
    return entry - float(t[0])


def ripple(t, y, window: float) -> float:
    """Peak to peak of y over the trailing ``window`` seconds (a steady oscillation's width); NaN
    when the signal is shorter than the window, which cannot show a steady state."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(t) == 0 or t[-1] - t[0] < window - 1e-9:
        return math.nan
    tail = y[t >= t[-1] - window - 1e-9]
    return float(np.ptp(tail))


def holds_band(settling: float, ripple_p2p: float, band: float) -> bool:
    """A signal holds a band +-band when it settled (with the hold) and its steady ripple fits in the
    band's width 2 band: a ripple wider than that leaves the band every period, wherever it is."""
    return math.isfinite(settling) and math.isfinite(ripple_p2p) and ripple_p2p <= 2.0 * band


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
