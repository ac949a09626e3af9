"""Changes made while a run goes on: from a live client (``LiveSteering``: what the Foxglove
server's clients asked for, records/live.py), and the same changes again from a log
(``SteeringReplay``), so that a run that was steered can be run again as it was.

Each change takes effect at the next communication step: a Real input is fixed at the value
from then on (as an event of the system file does), a tunable parameter is set in step mode.
Every change applied is recorded on the log's ``/steering`` channel at the time it applies from,
with its target, value, causality and source.
"""
from __future__ import annotations

from ..systems.model import Endpoint
from .manipulators import Manipulator


def steerable(system) -> dict[str, dict]:
    """"component.variable" -> {name, causality, value, min, max, unit} of every Real input and
    tunable Real parameter of the system's FMUs (what a live client may set)."""
    out = {}
    for comp in system.components:
        for v in system.descriptions[comp.name].modelVariables:
            if v.type != "Real" or not (v.causality == "input"
                                        or (v.causality == "parameter" and v.variability == "tunable")):
                continue
            name = f"{comp.name}.{v.name}"
            start = comp.parameters.get(v.name, v.start)
            try:
                value = float(start) if start is not None else 0.0
            except (TypeError, ValueError):
                value = 0.0
            out[name] = {"name": name, "causality": v.causality, "value": value,
                         "min": float(v.min) if v.min is not None else None,
                         "max": float(v.max) if v.max is not None else None, "unit": v.unit or ""}
    return out


class _Applies(Manipulator):
    """What both share: the inputs among the targets exposed, a change applied and recorded."""

    def __init__(self, targets: dict[str, str], record):
        self.causality = dict(targets)  # name -> "input" | "parameter"
        self.record = record            # (target, value, t, causality, source) -> None

    def exposed(self) -> list[Endpoint]:
        return [Endpoint.parse(n) for n, c in self.causality.items() if c == "input"]

    def apply(self, target: str, value: float, t: float, inputs, log, source: str) -> None:
        if self.causality[target] == "input":
            inputs.set(target, value)
        else:
            inputs.set_parameter(target, value, t)
        self.record(target, value, t, self.causality[target], source)
        log(f"{source}: {target} = {value!r} from t = {t:g} s")


class LiveSteering(_Applies):
    """Applies what the live server's clients asked for (``logger.commands``), before the next step;
    pause, play and the speed go to the pacer."""

    def __init__(self, logger, targets: dict[str, str], pacer, say):
        super().__init__(targets, lambda target, value, t, causality, source:
                         logger.steered(target, value, t, source, causality))
        self.commands = logger.commands
        self.pacer = pacer
        self.say = say  # a refusal, on the terminal

    def step_commencing(self, t: float, inputs, log) -> None:
        commands = self.commands
        while not commands.empty():
            message = commands.get_nowait()
            if "set" in message:
                self.apply(message["set"], float(message["value"]), t, inputs, log, "live")
            elif "refused" in message:
                log(message["refused"])
                self.say(message["refused"])
            elif message.get("playback") == "pause":
                self.pacer.pause()
                log(f"live: paused at t = {t:g} s")
            elif message.get("playback") == "play":
                self.pacer.resume()
                log(f"live: resumed at t = {t:g} s")
            elif message.get("playback") == "speed":
                self.pacer.set_factor(message["speed"])
                log(f"live: real-time factor {message['speed']:g} from t = {t:g} s")


class SteeringReplay(_Applies):
    """The changes a steered run recorded on ``/steering``, applied again at the same times."""

    def __init__(self, events: list[tuple[float, str, float, str]], record=lambda *a: None):
        """``events``: (t, target, value, causality), in time order."""
        super().__init__({target: causality for _, target, _, causality in events}, record)
        self.pending = sorted(events, key=lambda e: e[0])

    @classmethod
    def from_mcap(cls, path) -> "SteeringReplay":
        from ..records.logs import read_channels
        rows = read_channels(path, ["/steering"]).get("/steering", {})
        times = rows.get("t", [])
        return cls([(float(t), target, float(value), causality) for t, target, value, causality in
                    zip(times, rows.get("target", []), rows.get("value", []), rows.get("causality", []))])

    def step_commencing(self, t: float, inputs, log) -> None:
        while self.pending and self.pending[0][0] <= t + 1e-12:
            _, target, value, _ = self.pending.pop(0)
            self.apply(target, value, t, inputs, log, "replay")
