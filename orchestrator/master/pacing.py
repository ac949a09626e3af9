"""Real-time pacing: communication steps against the wall clock (libcosim's real-time mode).

``Pacer(factor)`` is an observer: after step k it waits until the wall clock reaches
``origin + (t_k - t_0) / factor`` (1: real time, 10: ten times faster). The deadline is absolute,
measured on the monotonic clock from the start of the loop, so the error of one sleep never adds
to the next: over the whole run the pace does not drift.

The achieved factor is measured over a sliding window of the last ``WINDOW_S`` of wall time. A run
that cannot keep up (behind its deadline and slower than asked over the window; a run shorter than
a window, over the whole run and more than ``JITTER_S`` behind at its end) is said once, with the
measured factor, and goes on as fast as it can; a run more than ``REBASE_S`` behind takes its
late start as the new origin, so that it does not race afterwards to make the time up.

Pause, resume and a new factor come from another thread (the live server's playback control):
each takes effect at the next step, and the deadlines start again from there.
"""
from __future__ import annotations

import collections
import math
import threading
import time

from .observers import Observer

WINDOW_S = 2.0      # the sliding window of the measured factor (wall seconds)
REBASE_S = 1.0      # behind by more: the late time becomes the new origin
SLOW_MARGIN = 0.98  # slower than this share of the factor over a full window: said once
JITTER_S = 0.02     # a run shorter than a window whose last step is this late still kept up: one
                    # scheduling delay of a shared host (5-10 ms, tests/master/test_live.py) is 2 %
                    # of a 0.5 s run, and says nothing of whether the run can keep its pace


class Pacer(Observer):
    def __init__(self, factor: float = 1.0, say=None, stop_requested=lambda: False):
        if not factor > 0:
            raise ValueError(f"real-time factor {factor!r}: valid is a number > 0")
        self.factor = float(factor)
        self._free = math.isinf(self.factor)
        self.say = say or (lambda text: None)   # one message, e.g. to the log and the terminal
        self.stop_requested = stop_requested    # a pause ends when the run is asked to stop
        self._origin = None                      # (wall, simulated time) the deadlines count from
        self._window: collections.deque = collections.deque()
        self._lock = threading.Lock()
        self._running = threading.Event()
        self._running.set()
        self._rebase = False
        self.slow_said = False
        self.lowest_window: float | None = None  # the slowest full window's factor
        self.wall0 = self.t0 = None
        self.paused_s = 0.0                      # wall time spent paused (not counted as behind)
        self.end = None
        self.steps = None

    # --- from another thread --------------------------------------------------------------
    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        with self._lock:
            self._rebase = True
        self._running.set()

    def set_factor(self, factor: float) -> None:
        if not factor > 0:
            raise ValueError(f"real-time factor {factor!r}: valid is a number > 0")
        with self._lock:
            self.factor = float(factor)
            self._rebase = True
            self._free = False

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    # --- the loop's side ------------------------------------------------------------------
    def started(self, run) -> None:
        self.steps = run.steps

    def stepped(self, k: int, t: float) -> None:
        if self._free and self._running.is_set() and self._origin is not None:
            return  # no factor (a live run nobody paced yet): nothing to wait for, nothing to measure
        now = time.monotonic()
        if self._origin is None:  # the initial values: the clock starts here
            self._origin = (now, t)
            self.wall0, self.t0 = now, t
            self._window.append((now, t))
            return
        if not self._running.is_set():
            waited = time.monotonic()
            while not self._running.wait(0.1):
                if self.stop_requested():
                    return
            self.paused_s += time.monotonic() - waited
            now = time.monotonic()
        with self._lock:
            factor = self.factor
            if self._rebase:
                self._rebase = False
                self._origin = (now, t)
                self._window.clear()
        wall_origin, t_origin = self._origin
        deadline = wall_origin + (t - t_origin) / factor
        if now < deadline:
            time.sleep(deadline - now)
            now = time.monotonic()
        elif now - deadline > REBASE_S:
            self._origin = (now, t)  # far behind: no race to make the time up later
        self._measure(now, t, factor)
        self.end = (now, t)
        if k == self.steps and not self.slow_said:  # a run shorter than a window: judged whole
            achieved = self.achieved()
            late = now - deadline
            if (achieved is not None and achieved < SLOW_MARGIN * factor and late > JITTER_S
                    and math.isfinite(factor)):
                self._slow(factor, achieved, "over the whole run")

    def _measure(self, now: float, t: float, factor: float) -> None:
        window = self._window
        window.append((now, t))
        while len(window) > 2 and now - window[1][0] >= WINDOW_S:
            window.popleft()
        wall_a, t_a = window[0]
        if now - wall_a < WINDOW_S:
            return
        achieved = (t - t_a) / (now - wall_a)
        if self.lowest_window is None or achieved < self.lowest_window:
            self.lowest_window = achieved
        if achieved < SLOW_MARGIN * factor and not self.slow_said and math.isfinite(factor):
            self._slow(factor, achieved, f"over the last {WINDOW_S:g} s of wall time")

    def _slow(self, factor: float, achieved: float, where: str) -> None:
        self.slow_said = True
        if self.lowest_window is None or achieved < self.lowest_window:
            self.lowest_window = achieved
        self.say(f"real time: cannot keep up with {factor:g}x: {achieved:.3g}x measured {where}; going on "
                 f"as fast as it can")

    def achieved(self) -> float | None:
        """The whole run's factor: simulated time over wall time, pauses left out."""
        if self.end is None:
            return None
        wall = self.end[0] - self.wall0 - self.paused_s
        return (self.end[1] - self.t0) / wall if wall > 0 else None

    def finished(self, result) -> None:
        if not math.isfinite(self.factor):
            return  # as fast as it could (a live run nobody gave a factor): nothing to report
        result.realtime = {"asked": self.factor, "achieved": self.achieved(), "slowest_window": self.lowest_window,
                           "kept_up": not self.slow_said}
