"""The vehicle on a map, for a live run and its log: an observer that integrates the position
from the plant's speed and heading and publishes, in Foxglove's well-known schemas (protobuf,
foxglove-sdk's messages):

    /vehicle/tf      foxglove.FrameTransform  world -> auv, every 0.1 s of simulated time
    /vehicle/path    foxglove.PosesInFrame    the track so far (a pose a second), every 2 s
    /vehicle/scene   foxglove.SceneUpdate     the hull (a box) and the desired heading (an arrow),
                                              in the auv frame (frame-locked), every 0.5 s

The heading model has no sway and no current: the position integrates north' = U cos(psi),
east' = U sin(psi) (trapezoidal, over every step). Foxglove's 3D frame is right-handed with z up,
so "world" is east-north-up: x = east, y = north, yaw = pi/2 - psi (a heading is clockwise from
north). The observer joins a run through the entry point ``orchestrator.live_views`` (any run with
``--live`` whose system has a ``plant`` with ``psi`` and ``U``), or ``observers=[VehiclePose()]``.
"""
from __future__ import annotations

import math

from orchestrator import Observer

# A pose every 0.1 s; the track keeps one a second and is sent every 2 s: a 400 s run sends 200
# tracks of at most 400 poses, not 4000 of 4000 (which cost more than the run)
TF_EVERY_S, TRACK_EVERY_S, PATH_EVERY_S, SCENE_EVERY_S = 0.1, 1.0, 2.0, 0.5
HULL = (1.6, 0.19, 0.19)  # m, a REMUS-100-sized box (length, beam, height)


def _yaw_enu(psi: float) -> float:
    return math.pi / 2.0 - psi


class VehiclePose(Observer):
    """Needs foxglove-sdk (the [live] extra) for the messages' encoding."""

    def __init__(self, plant: str = "plant", reference: str = "reference"):
        self.plant, self.reference = plant, reference
        self.log = None
        self.north = self.east = 0.0
        self._poses: list = []  # the track so far, as foxglove Poses (each made once)

    def signals(self):
        return {f"{self.plant}.psi", f"{self.plant}.U", f"{self.reference}.psi_d"}

    def publishes_to(self, log) -> None:
        from foxglove.messages import FrameTransform, PosesInFrame, SceneUpdate
        self.log = log
        self.channels = {topic: log.add_channel(topic, "protobuf", schema.name, schema.encoding, schema.data)
                         for topic, schema in (("/vehicle/tf", FrameTransform.get_schema()),
                                               ("/vehicle/path", PosesInFrame.get_schema()),
                                               ("/vehicle/scene", SceneUpdate.get_schema()))}

    def started(self, run) -> None:
        view = run.components[self.plant]
        names = [v.name for v in view.variables]
        self._reals, self._i_psi, self._i_U = view.arrays[0], names.index("psi"), names.index("U")
        ref = run.components.get(self.reference)
        ref_names = [v.name for v in ref.variables] if ref is not None else []
        if "psi_d" in ref_names:
            self._ref_reals, self._i_psi_d = ref.arrays[0], ref_names.index("psi_d")
        else:  # no reference: the arrow shows the heading itself
            self._ref_reals, self._i_psi_d = self._reals, self._i_psi
        h = run.system.step
        self._half_h = 0.5 * h
        self._tf_every = max(1, round(TF_EVERY_S / h))
        # the others on the transforms' grid, so that every step past the test below publishes
        self._track_every = self._tf_every * max(1, round(TRACK_EVERY_S / TF_EVERY_S))
        self._path_every = self._tf_every * max(1, round(PATH_EVERY_S / TF_EVERY_S))
        self._scene_every = self._tf_every * max(1, round(SCENE_EVERY_S / TF_EVERY_S))
        self._north_rate = self._east_rate = None

    def stepped(self, k: int, t: float) -> None:
        # every step (a few arithmetic operations: this runs in the master's loop)
        psi = self._reals[self._i_psi]
        U = self._reals[self._i_U]
        north_rate, east_rate = U * math.cos(psi), U * math.sin(psi)
        if self._north_rate is not None:  # trapezoidal over the step just taken
            self.north += self._half_h * (self._north_rate + north_rate)
            self.east += self._half_h * (self._east_rate + east_rate)
        self._north_rate, self._east_rate = north_rate, east_rate
        if k % self._tf_every or self.log is None:
            return
        if k % self._track_every == 0:
            from foxglove.messages import Pose, Vector3  # each pose made once: the track is sent again and again
            self._poses.append(Pose(position=Vector3(x=self.east, y=self.north, z=0.0),
                                    orientation=_quaternion(_yaw_enu(psi))))
        self._publish_pose(t, psi)
        if k % self._scene_every == 0:
            self._publish_scene(t, psi)
        if k % self._path_every == 0:
            self._publish_path(t)

    def _publish_pose(self, t: float, psi: float) -> None:
        from foxglove.messages import FrameTransform, Vector3
        self.log.publish(self.channels["/vehicle/tf"], t, FrameTransform(
            timestamp=_timestamp(t), parent_frame_id="world", child_frame_id="auv",
            translation=Vector3(x=self.east, y=self.north, z=0.0), rotation=_quaternion(_yaw_enu(psi))).encode())

    def _publish_scene(self, t: float, psi: float) -> None:
        """In the auv frame, locked to it (the 3D panel moves it with each transform): the hull
        along x, the desired heading as an arrow turned by psi - psi_d from it."""
        from foxglove.messages import ArrowPrimitive, Color, CubePrimitive, Pose, SceneEntity, SceneUpdate, Vector3
        origin = Vector3(x=0.0, y=0.0, z=0.0)
        turn = psi - self._ref_reals[self._i_psi_d]  # the desired heading, seen from the hull
        scene = SceneUpdate(entities=[SceneEntity(
            timestamp=_timestamp(t), frame_id="auv", id="auv", frame_locked=True,
            cubes=[CubePrimitive(pose=Pose(position=origin, orientation=_quaternion(0.0)),
                                 size=Vector3(x=HULL[0], y=HULL[1], z=HULL[2]),
                                 color=Color(r=1.0, g=0.8, b=0.1, a=1.0))],
            arrows=[ArrowPrimitive(pose=Pose(position=origin, orientation=_quaternion(turn)),
                                   shaft_length=2.0, shaft_diameter=0.05, head_length=0.4, head_diameter=0.15,
                                   color=Color(r=0.2, g=0.6, b=1.0, a=1.0))])])
        self.log.publish(self.channels["/vehicle/scene"], t, scene.encode())

    def _publish_path(self, t: float) -> None:
        from foxglove.messages import PosesInFrame
        self.log.publish(self.channels["/vehicle/path"], t,
                         PosesInFrame(timestamp=_timestamp(t), frame_id="world", poses=self._poses).encode())


def _timestamp(t: float):
    from foxglove.messages import Timestamp
    stamp = int(round(t * 1e9))
    return Timestamp(sec=stamp // 1_000_000_000, nsec=stamp % 1_000_000_000)


def _quaternion(yaw: float):
    from foxglove.messages import Quaternion
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def views(system) -> list[Observer]:
    """The entry point ``orchestrator.live_views``: the pose of a system with a plant that has a
    heading and a speed."""
    plant = next((c for c in system.components if c.name == "plant"), None)
    if plant is None:
        return []
    names = {v.name for v in system.descriptions[plant.name].modelVariables}
    return [VehiclePose()] if {"psi", "U"} <= names else []
