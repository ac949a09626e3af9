"""Who changes inputs over time: the system file's ``events`` (a stuck rudder, a sensor fault).

From its time ``at`` on, an event makes an input take a fixed value instead of its connection.
"""
from __future__ import annotations

from .algorithm import Plan
from .system import Event


class ScheduledEvents:
    def __init__(self, events: list[Event], plan: Plan):
        self.pending = sorted(events, key=lambda e: e.at)
        self.plan = plan

    def __bool__(self) -> bool:
        return bool(self.pending)

    def apply(self, t: float) -> list[Event]:
        """Make the events due at t (within round-off) take effect; return them."""
        due = []
        while self.pending and self.pending[0].at <= t + 1e-12:
            ev = self.pending.pop(0)
            self.plan.hold(ev.target.component, ev.target.variable, ev.value)
            due.append(ev)
        return due
