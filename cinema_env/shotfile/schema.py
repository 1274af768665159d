"""The scenario file format: pydantic models of one YAML shot, and their conversion to scene.py.

Each model mirrors one frozen dataclass of `cinema_env.scene` and rejects unknown keys and
values of the wrong type (numbers are not read from strings, booleans are not numbers), and
bounds list lengths, rates, durations, speeds and magnitudes (`cinema_env.shotfile.limits`).
What a single value or a single object can check (sizes > 0, a door that fits its wall, a pixel
inside the image) is checked here; checks across the file (drone starts against obstacles,
subject and drone indices, rates) are in `cinema_env.shotfile.loader`. Units: SI, except the
angles a person types (``yaw_deg``, ``gimbal_pitch_deg``), which are degrees in the file and
radians in the scene. Positions are world ENU (m); pixels are in the Bebop 2 image (u right, v
down, px).

Polymorphic entries (obstacles, actor motions, events) carry a ``type`` key; error paths leave
it out (``obstacles[0].radius_m``, not ``obstacles[0].cylinder.radius_m``). This module holds
the file, its drones, shots, rails, zoom, events, flight volume and sensor noise; the
obstacles and actors are in `cinema_env.shotfile.schema_bodies`, the bounded value types in
`cinema_env.shotfile.fields`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, Strict, field_validator, model_validator

from cinema_env import scene
from cinema_env.camera import BEBOP2_INTRINSICS
from cinema_env.model import DEFAULT_PARAMS
from cinema_env.shotfile import limits
from cinema_env.shotfile.fields import (
    Index,
    Name,
    NonNegative,
    Positive,
    Rail,
    Real,
    StrictModel,
    Vec2,
    Vec3,
)
from cinema_env.shotfile.schema_bodies import (
    ActorModel,
    BoxModel,
    CylinderModel,
    HouseModel,
    Motion,
    Obstacle,
    RandomModel,
    WaypointsModel,
)
from cinema_env.subject_rails import initial_rail_points, reference_point
from cinema_env.zoom import BEBOP2_ZOOM, ZoomSpec


class FramingModel(StrictModel):
    """`scene.FramingTarget`: subject index, image pixel (u, v, px), distance (m), weights."""

    subject: Index
    pixel: Vec2
    distance_m: Positive
    image_weight: NonNegative = scene.FramingTarget.image_weight
    distance_weight: NonNegative = scene.FramingTarget.distance_weight

    @field_validator("pixel")
    @classmethod
    def _in_image(cls, pixel: Vec2) -> Vec2:
        w, h = BEBOP2_INTRINSICS.width_px, BEBOP2_INTRINSICS.height_px
        if not (0 <= pixel[0] < w and 0 <= pixel[1] < h):
            raise ValueError(f"{pixel} is outside the {w} x {h} px image")
        return pixel

    def to_scene(self) -> scene.FramingTarget:
        return scene.FramingTarget(
            subject=self.subject, pixel=self.pixel, distance_m=self.distance_m,
            image_weight=self.image_weight, distance_weight=self.distance_weight,
        )


Framing = Annotated[list[FramingModel], Field(max_length=limits.MAX_FRAMING_TARGETS)]


class _SubjectRailModel(StrictModel):
    """A subject-relative rail (`scene.SubjectRail`): the subject's index, its frame's axes
    ("heading": x along the smoothed walking direction; "world": x east) and the heading
    (degrees, world yaw) until the subject has walked."""

    subject: Index
    axes: Literal["heading", "world"] = "heading"
    initial_heading_deg: Real = 0.0

    def _rail(self, path: scene.OrbitPath | scene.FollowPath | scene.FramePath
              ) -> scene.SubjectRail:
        return scene.SubjectRail(
            subject=self.subject, path=path, axes=self.axes,
            initial_heading_rad=math.radians(self.initial_heading_deg),
        )


class OrbitRailModel(_SubjectRailModel):
    """`scene.OrbitPath`: radius (m), height above the subject (m), angular speed (deg/s) or
    period (s), direction, bearing at time 0 (degrees; 0 ahead, 90 on the subject's left)."""

    type: Literal["orbit"]
    radius_m: Positive
    height_m: Real
    angular_speed_deg_s: NonNegative | None = None
    period_s: Positive | None = None
    direction: Literal["ccw", "cw"] = "ccw"
    start_bearing_deg: Real = 180.0

    @model_validator(mode="after")
    def _one_rate(self) -> OrbitRailModel:
        if (self.angular_speed_deg_s is None) == (self.period_s is None):
            raise ValueError("give exactly one of angular_speed_deg_s and period_s")
        return self

    def to_scene(self) -> scene.SubjectRail:
        rate = (2 * math.pi / self.period_s if self.period_s is not None
                else math.radians(self.angular_speed_deg_s or 0.0))
        return self._rail(scene.OrbitPath(
            radius_m=self.radius_m, height_m=self.height_m, angular_speed_rad_s=rate,
            direction=self.direction, start_bearing_rad=math.radians(self.start_bearing_deg),
        ))


class FollowRailModel(_SubjectRailModel):
    """`scene.FollowPath`: the offset behind, beside (left positive) and above the subject (m)."""

    type: Literal["follow"]
    behind_m: Real
    beside_m: Real = 0.0
    above_m: Real = 0.0

    def to_scene(self) -> scene.SubjectRail:
        return self._rail(scene.FollowPath(behind_m=self.behind_m, beside_m=self.beside_m,
                                           above_m=self.above_m))


class RevealRailModel(_SubjectRailModel):
    """`scene.FramePath` with a speed: the path (subject frame, m) travelled at `speed_m_s`
    (m/s) from `start_time_s` (s)."""

    type: Literal["reveal"]
    path_points: Rail
    speed_m_s: Positive
    start_time_s: NonNegative = 0.0

    def to_scene(self) -> scene.SubjectRail:
        return self._rail(scene.FramePath(points=tuple(self.path_points),
                                          speed_m_s=self.speed_m_s,
                                          start_time_s=self.start_time_s))


class PolylineRailModel(_SubjectRailModel):
    """`scene.FramePath` without a speed: a whole polyline in the subject frame (m)."""

    type: Literal["polyline"]
    points: Rail

    def to_scene(self) -> scene.SubjectRail:
        return self._rail(scene.FramePath(points=tuple(self.points)))


SubjectRailEntry = Annotated[
    OrbitRailModel | FollowRailModel | RevealRailModel | PolylineRailModel,
    Field(discriminator="type"),
]


class ShotModel(StrictModel):
    """`scene.Shot`: the virtual rail (world points, m) or a subject-relative rail, framing
    targets, progress weight, visibility cost form."""

    rail: Rail | None = None
    subject_rail: SubjectRailEntry | None = None
    framing: Framing = []
    beta: NonNegative = scene.Shot.beta
    visibility: Literal["image", "paper"] | None = None
    """The mutual-visibility cost: "image" (the image rectangle, cooperative) or "paper"
    (eq. 10's view cone); unset: the weights' choice (the image form by default)."""

    @model_validator(mode="after")
    def _one_rail(self) -> ShotModel:
        if (self.rail is None) == (self.subject_rail is None):
            raise ValueError("give exactly one of rail (world points) and subject_rail")
        return self

    def to_scene(self, subject_starts: tuple[scene.Vec3 | None, ...]) -> scene.Shot:
        """The shot; a subject rail's `rail_points` placed at its subject's start (in
        `subject_starts`, world m; none where the subject or its start is unknown)."""
        relative = self.subject_rail.to_scene() if self.subject_rail is not None else None
        if relative is None:
            points = tuple(self.rail or ())
        else:
            start = (subject_starts[relative.subject]
                     if relative.subject < len(subject_starts) else None)
            points = () if start is None else tuple(
                (float(x), float(y), float(z))
                for x, y, z in initial_rail_points(relative, start).tolist()
            )
        return scene.Shot(
            rail_points=points,
            framing=tuple(f.to_scene() for f in self.framing),
            beta=self.beta,
            visibility=self.visibility,
            subject_rail=relative,
        )


class ZoomModel(StrictModel):
    """`cinema_env.zoom.ZoomSpec`: the zoom factors the drone may use (1 = the widest crop),
    the rate of a full zoom input (zoom factor per second) and the start factor. That they
    lie within the camera's is checked by the loader (`ZoomSpec.check`)."""

    range: tuple[Positive, Positive] = (1.0, BEBOP2_ZOOM.max_factor)
    rate_per_s: Positive = BEBOP2_ZOOM.max_rate_per_s
    start: Positive = 1.0

    def to_scene(self) -> ZoomSpec:
        return ZoomSpec(
            min_factor=self.range[0], max_factor=self.range[1], rate_per_s=self.rate_per_s,
            start_factor=self.start,
        )


_GIMBAL_PITCH_RANGE_DEG = tuple(math.degrees(a) for a in DEFAULT_PARAMS.gimbal_pitch_range_rad)


class DroneModel(StrictModel):
    """`scene.DroneSpec`: start position (m; default the rail's first point), yaw and gimbal
    pitch (degrees; pitch positive down, within the gimbal's range), and the shot."""

    name: Name
    shot: ShotModel
    start_position: Vec3 | None = None
    yaw_deg: Real = 0.0
    gimbal_pitch_deg: Real = 0.0
    zoom: ZoomModel | None = None
    """Digital zoom as a control (`cinema_env.zoom`); unset: a fixed lens at the widest."""

    @field_validator("gimbal_pitch_deg")
    @classmethod
    def _gimbal_range(cls, pitch_deg: float) -> float:
        lo, hi = _GIMBAL_PITCH_RANGE_DEG
        if not lo <= pitch_deg <= hi:
            raise ValueError(
                f"{pitch_deg} is outside the gimbal's range [{lo:.0f}, {hi:.0f}] degrees"
            )
        return pitch_deg

    def to_scene(self, subject_starts: tuple[scene.Vec3 | None, ...]) -> scene.DroneSpec:
        """The drone; its start by default its rail's first point (a timed subject rail's:
        its reference point at time 0)."""
        shot = self.shot.to_scene(subject_starts)
        relative = shot.subject_rail
        subject_start = (subject_starts[relative.subject]
                         if relative is not None and shot.rail_points else None)
        if not shot.rail_points:  # (an unknown subject or start: the loader reports it)
            default: scene.Vec3 = (0.0, 0.0, 0.0)
        elif relative is None or subject_start is None:
            default = shot.rail_points[0]
        else:
            x, y, z = reference_point(relative, subject_start).tolist()
            default = (x, y, z)
        start = default if self.start_position is None else self.start_position
        return scene.DroneSpec(
            name=self.name, start_position=start, shot=shot,
            start_yaw_rad=math.radians(self.yaw_deg),
            start_gimbal_pitch_rad=math.radians(self.gimbal_pitch_deg),
            zoom=None if self.zoom is None else self.zoom.to_scene(),
        )


class RailChangeModel(StrictModel):
    """`scene.RailChange`: at `time_s` (s) drone `drone` gets a new rail (world points, m)."""

    type: Literal["rail_change"]
    time_s: Real
    drone: Index
    rail: Rail

    def to_scene(self) -> scene.RailChange:
        return scene.RailChange(time_s=self.time_s, drone=self.drone, rail_points=tuple(self.rail))


class FramingChangeModel(StrictModel):
    """`scene.FramingChange`: at `time_s` (s) drone `drone` gets new framing targets."""

    type: Literal["framing_change"]
    time_s: Real
    drone: Index
    framing: Framing

    def to_scene(self) -> scene.FramingChange:
        return scene.FramingChange(
            time_s=self.time_s, drone=self.drone,
            framing=tuple(f.to_scene() for f in self.framing),
        )


class BetaChangeModel(StrictModel):
    """`scene.BetaChange`: at `time_s` (s) drone `drone` switches its progress weight beta."""

    type: Literal["beta_change"]
    time_s: Real
    drone: Index
    beta: NonNegative

    def to_scene(self) -> scene.BetaChange:
        return scene.BetaChange(time_s=self.time_s, drone=self.drone, beta=self.beta)


Event = Annotated[
    RailChangeModel | FramingChangeModel | BetaChangeModel, Field(discriminator="type")
]


class FlightVolumeModel(StrictModel):
    """`scene.FlightVolume`: the box (world, m) a drone must stay in."""

    min_corner: Vec3 = scene.FlightVolume.min_corner
    max_corner: Vec3 = scene.FlightVolume.max_corner

    @model_validator(mode="after")
    def _ordered(self) -> FlightVolumeModel:
        if not all(lo < hi for lo, hi in zip(self.min_corner, self.max_corner, strict=True)):
            raise ValueError(
                f"min_corner {self.min_corner} must lie below max_corner {self.max_corner} "
                "on every axis"
            )
        return self

    def to_scene(self) -> scene.FlightVolume:
        return scene.FlightVolume(min_corner=self.min_corner, max_corner=self.max_corner)


class SensorNoiseModel(StrictModel):
    """`scene.SensorNoise`: standard deviations of the measurements (m; the drones' attitude
    in degrees) and the drones' pose rate (Hz)."""

    actor_position_std_m: NonNegative = scene.SensorNoise.actor_position_std_m
    drone_position_std_m: NonNegative = scene.SensorNoise.drone_position_std_m
    drone_attitude_std_deg: NonNegative = math.degrees(scene.SensorNoise.drone_attitude_std_rad)
    drone_pose_rate_hz: Annotated[
        float, Strict(), Field(ge=limits.MIN_CONTROL_HZ, le=limits.MAX_PHYSICS_HZ)
    ] = scene.SensorNoise.drone_pose_rate_hz

    def to_scene(self) -> scene.SensorNoise:
        return scene.SensorNoise(
            actor_position_std_m=self.actor_position_std_m,
            drone_position_std_m=self.drone_position_std_m,
            drone_attitude_std_rad=math.radians(self.drone_attitude_std_deg),
            drone_pose_rate_hz=self.drone_pose_rate_hz,
        )


class ScenarioFile(StrictModel):
    """A whole scenario file; `to_scene` gives the `scene.Scenario`."""

    name: Name
    description: Annotated[
        str, Strict(), Field(max_length=limits.MAX_DESCRIPTION_CHARS)
    ] = scene.Scenario.description
    duration_s: Annotated[
        float, Strict(), Field(gt=0, le=limits.MAX_DURATION_S)
    ] = scene.Scenario.duration_s
    control_hz: Annotated[
        float, Strict(), Field(ge=limits.MIN_CONTROL_HZ, le=limits.MAX_CONTROL_HZ)
    ] = scene.Scenario.control_hz
    physics_hz: Annotated[
        float, Strict(), Field(gt=0, le=limits.MAX_PHYSICS_HZ)
    ] = scene.Scenario.physics_hz
    flight_volume: FlightVolumeModel = FlightVolumeModel()
    sensor_noise: SensorNoiseModel = SensorNoiseModel()
    obstacles: Annotated[list[Obstacle], Field(max_length=limits.MAX_OBSTACLES)] = []
    actors: Annotated[list[ActorModel], Field(max_length=limits.MAX_ACTORS)] = []
    drones: Annotated[list[DroneModel], Field(min_length=1, max_length=limits.MAX_DRONES)]
    events: Annotated[list[Event], Field(max_length=limits.MAX_EVENTS)] = []

    def to_scene(self) -> scene.Scenario:
        actors = tuple(a.to_scene() for a in self.actors)
        starts = tuple(scene.subject_start(actor) for actor in actors)
        return scene.Scenario(
            name=self.name,
            drones=tuple(d.to_scene(starts) for d in self.drones),
            actors=actors,
            obstacles=tuple(o.to_scene() for o in self.obstacles),
            duration_s=self.duration_s,
            control_hz=self.control_hz,
            physics_hz=self.physics_hz,
            flight_volume=self.flight_volume.to_scene(),
            sensor_noise=self.sensor_noise.to_scene(),
            events=tuple(e.to_scene() for e in self.events),
            description=self.description,
        )


__all__ = [
    "ActorModel", "BoxModel", "CylinderModel", "HouseModel", "Motion", "Obstacle", "RandomModel",
    "ScenarioFile", "WaypointsModel",
]
