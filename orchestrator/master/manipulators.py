"""Who changes inputs over time (libcosim's manipulators): told ``step_commencing`` before every
step, they act on inputs only through ``InputModifiers``.

``ScheduledEvents`` are the system file's ``events`` (a stuck rudder, a sensor fault): from its
time ``at`` on, an event makes an input take a fixed value instead of its connection.
"""
from __future__ import annotations

from ..systems.model import Endpoint, Event
from .algorithm import InputModifiers


class Manipulator:
    def exposed(self) -> list[Endpoint]:
        """The inputs this manipulator may set (the plan gives each a slot, connected or not)."""
        return []

    def step_commencing(self, t: float, inputs: InputModifiers, log) -> None:
        """Called before the step from t; ``log(message)`` records what was done."""


class ScheduledEvents(Manipulator):
    def __init__(self, events: list[Event]):
        self.pending = sorted(events, key=lambda e: e.at)

    def exposed(self) -> list[Endpoint]:
        return [e.target for e in self.pending]

    def step_commencing(self, t: float, inputs: InputModifiers, log) -> None:
        while self.pending and self.pending[0].at <= t + 1e-12:  # due within round-off
            ev = self.pending.pop(0)
            inputs.set(ev.target, ev.value)
            log(f"event: {ev.target} = {ev.value!r} from t = {ev.at:g} s")
