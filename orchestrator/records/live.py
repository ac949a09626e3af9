"""The live sink of the log writer: a Foxglove WebSocket server (foxglove-sdk) that streams every
message the writer encodes, on the MCAP file's channels with the same encodings and bytes (one
path, two sinks: logwriter.py hands each message to both), broadcasts the simulated time, and
passes what a client asks for back to the master:

- the parameters capability lists the steerable variables (the components' tunable parameters
  and Real inputs, with their ranges); a set request is checked here (a known name, a finite
  number, in range) and goes to the master, which applies it at the next communication step;
- playback control: pause, play and the speed (the real-time factor).

To the master these go as JSON lines on the writer's standard output (``{"set": ..., "value":
...}``, ``{"playback": ...}``, ``{"refused": ...}``, ``{"listening": port}``); the master reads
them in a thread (records/mcap_logger.py). Nothing a client sends can stop the writer: a request
that cannot be taken is refused with one line, to the client and to the run's log.
"""
from __future__ import annotations

import json
import math
import sys
import threading

import foxglove
from foxglove.websocket import (Capability, PlaybackCommand, PlaybackState, PlaybackStatus, ServerListener,
                                StatusLevel)

_OUT = threading.Lock()


def tell_master(message: dict) -> None:
    """One JSON line to the master (the writer's standard output; the final report is the last)."""
    with _OUT:
        sys.stdout.write(json.dumps(message) + "\n")
        sys.stdout.flush()


class LiveSink:
    def __init__(self, config: dict):
        self.context = foxglove.Context()
        self.steerable = {p["name"]: p for p in config["steerable"]}
        self.values = {p["name"]: float(p["value"]) for p in config["steerable"]}
        self.last_stamp = int(config["start_ns"])
        self.speed = float(config.get("factor") or 1.0)
        self.paused = False
        self.channels: dict[str, foxglove.Channel] = {}
        # (client, channel topic) subscriptions: with none, the writer skips this sink altogether
        self.subscriptions: set = set()
        listener = _Listener(self)
        self.server = foxglove.start_server(
            name=config.get("name") or "orchestrator", host=config["host"], port=int(config["port"]),
            capabilities=[Capability.Parameters, Capability.Time, Capability.PlaybackControl],
            server_listener=listener, context=self.context,
            playback_time_range=(int(config["start_ns"]), int(config["stop_ns"])))
        tell_master({"listening": self.server.port})

    def channel(self, topic: str, encoding: str, schema_name: str, schema_encoding: str, schema: bytes,
                metadata: dict | None = None) -> None:
        self.channels[topic] = foxglove.Channel(
            topic, message_encoding=encoding, context=self.context,
            schema=foxglove.Schema(name=schema_name, encoding=schema_encoding, data=schema),
            metadata={k: str(v) for k, v in (metadata or {}).items()})

    def log(self, topic: str, data: bytes, stamp: int) -> None:
        self.channels[topic].log(data, log_time=stamp)

    def time(self, stamp: int) -> None:
        self.last_stamp = stamp
        self.server.broadcast_time(stamp)

    def steered(self, name: str, value: float) -> None:
        """The master applied a change: the clients see the parameter's new value."""
        if name in self.values:
            self.values[name] = value
            self.server.publish_parameter_values([foxglove.Parameter(name, value=value)])

    def close(self) -> None:
        try:
            self.server.broadcast_playback_state(PlaybackState(status=PlaybackStatus.Ended,
                                                               current_time=self.last_stamp,
                                                               playback_speed=self.speed, did_seek=False,
                                                               request_id=None))
        finally:
            self.server.stop()

    # --- what clients ask for (server threads) ---------------------------------------------------
    def refuse(self, text: str) -> None:
        tell_master({"refused": text})
        try:
            self.server.publish_status(text, StatusLevel.Warning)
        except Exception:
            pass

    def check(self, name: str, value) -> float | None:
        spec = self.steerable.get(name)
        if spec is None:
            self.refuse(f"live: cannot set {name!r}: not a tunable parameter or a Real input of the run "
                        f"(these are: {', '.join(sorted(self.steerable))})")
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.refuse(f"live: cannot set {name} to {value!r}: valid is a finite number")
            return None
        low, high = spec.get("min"), spec.get("max")
        if (low is not None and value < low) or (high is not None and value > high):
            self.refuse(f"live: cannot set {name} to {value!r}: valid is in [{low if low is not None else '-inf'}, "
                        f"{high if high is not None else 'inf'}]")
            return None
        return float(value)


class _Listener(ServerListener):
    def __init__(self, sink: LiveSink):
        self.sink = sink

    def on_subscribe(self, client, channel):
        self.sink.subscriptions.add((client.id, channel.topic))

    def on_unsubscribe(self, client, channel):
        self.sink.subscriptions.discard((client.id, channel.topic))

    def on_get_parameters(self, client, param_names, request_id=None):
        names = param_names or sorted(self.sink.values)
        return [foxglove.Parameter(n, value=self.sink.values[n]) for n in names if n in self.sink.values]

    def on_set_parameters(self, client, parameters, request_id=None):
        for p in parameters:
            try:
                value = p.get_value()
            except Exception as err:  # a value the SDK cannot read back
                self.sink.refuse(f"live: cannot set {p.name!r}: {err}")
                continue
            value = self.sink.check(p.name, value)
            if value is not None:
                tell_master({"set": p.name, "value": value})
        # the values in force (the master's applied changes are published as they happen)
        return [foxglove.Parameter(n, value=v) for n, v in sorted(self.sink.values.items())]

    def on_playback_control_request(self, request):
        sink = self.sink
        speed = request.playback_speed
        if isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0 and speed != sink.speed:
            sink.speed = float(speed)
            tell_master({"playback": "speed", "speed": sink.speed})
        if request.seek_time is not None:
            sink.refuse("live: a running simulation cannot seek; the request is ignored")
        paused = request.playback_command == PlaybackCommand.Pause
        if paused != sink.paused:
            sink.paused = paused
            tell_master({"playback": "pause" if paused else "play"})
        return PlaybackState(status=PlaybackStatus.Paused if sink.paused else PlaybackStatus.Playing,
                             current_time=sink.last_stamp, playback_speed=sink.speed, did_seek=False,
                             request_id=request.request_id)
