"""The public shot description: obstacles, actors, drones, rails, framing targets, timed events.

These frozen dataclasses are what a scenario file becomes after validation
(`cinema_env.shotfile.load`), what the PyBullet world builds, and what a policy may read besides
its observation. Units: SI (metres, seconds, radians); positions in world ENU; pixels in the
camera image (u right, v down, origin top-left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from cinema_env.zoom import ZoomSpec

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]


@dataclass(frozen=True)
class Box:
    """An axis-aligned-in-yaw box: centre (world, m), half extents (m), yaw about z (rad)."""

    center: Vec3
    half_extents: Vec3
    yaw_rad: float = 0.0
    name: str = "box"
    color: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 1.0)

    def contains(self, point: np.ndarray, margin_m: float = 0.0) -> bool:
        """True when a world point (3,) lies inside the box grown by `margin_m`."""
        local = _to_local(np.asarray(point, dtype=float) - np.asarray(self.center), self.yaw_rad)
        return bool(np.all(np.abs(local) <= np.asarray(self.half_extents) + margin_m))

    def contains_xy(self, xy: np.ndarray, margin_m: float = 0.0) -> bool:
        """True when a ground point (2,) lies inside the box's footprint grown by `margin_m`."""
        d = np.asarray(xy, dtype=float)[:2] - np.asarray(self.center[:2])
        local = _to_local(np.array([d[0], d[1], 0.0]), self.yaw_rad)[:2]
        return bool(np.all(np.abs(local) <= np.asarray(self.half_extents[:2]) + margin_m))


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (pillar): base centre (world, m), radius (m), height (m)."""

    base_center: Vec3
    radius_m: float
    height_m: float
    name: str = "cylinder"
    color: tuple[float, float, float, float] = (0.55, 0.5, 0.45, 1.0)

    def contains(self, point: np.ndarray, margin_m: float = 0.0) -> bool:
        """True when a world point (3,) lies inside the cylinder grown by `margin_m`."""
        p = np.asarray(point, dtype=float)
        z0 = self.base_center[2]
        inside_z = z0 - margin_m <= p[2] <= z0 + self.height_m + margin_m
        return inside_z and self.contains_xy(p[:2], margin_m)

    def contains_xy(self, xy: np.ndarray, margin_m: float = 0.0) -> bool:
        """True when a ground point (2,) lies inside the footprint grown by `margin_m`."""
        d = np.asarray(xy, dtype=float)[:2] - np.asarray(self.base_center[:2])
        return bool(np.hypot(d[0], d[1]) <= self.radius_m + margin_m)


@dataclass(frozen=True)
class House:
    """Four walls with a door, no roof: the set of the paper's Fig. 8 shot.

    `origin` is the centre of the floor (world, m); `size` the outer footprint (x, y) in m;
    the door is a gap of `door_width_m` x `door_height_m` centred in the wall on `door_side`.
    """

    origin: Vec2
    size: Vec2
    height_m: float = 2.6
    wall_thickness_m: float = 0.15
    door_width_m: float = 1.2
    door_height_m: float = 2.1
    door_side: Literal["south", "north", "east", "west"] = "south"
    name: str = "house"

    def to_boxes(self) -> tuple[Box, ...]:
        """The walls (and the lintel over the door) as boxes."""
        ox, oy = self.origin
        sx, sy = self.size
        t, h = self.wall_thickness_m, self.height_m
        walls = {
            "south": ((ox, oy - sy / 2 + t / 2), sx, "x"),
            "north": ((ox, oy + sy / 2 - t / 2), sx, "x"),
            "west": ((ox - sx / 2 + t / 2, oy), sy, "y"),
            "east": ((ox + sx / 2 - t / 2, oy), sy, "y"),
        }
        boxes: list[Box] = []
        for side, ((cx, cy), length, axis) in walls.items():
            if side != self.door_side:
                boxes.append(_wall_box(cx, cy, length, axis, t, 0.0, h, f"{self.name}_{side}"))
                continue
            piece = (length - self.door_width_m) / 2
            offset = self.door_width_m / 2 + piece / 2
            for sign, label in ((-1.0, "a"), (1.0, "b")):
                px, py = (cx + sign * offset, cy) if axis == "x" else (cx, cy + sign * offset)
                boxes.append(
                    _wall_box(px, py, piece, axis, t, 0.0, h, f"{self.name}_{side}_{label}")
                )
            boxes.append(
                _wall_box(
                    cx, cy, self.door_width_m, axis, t, self.door_height_m, h,
                    f"{self.name}_{side}_lintel",
                )
            )
        return tuple(boxes)


Obstacle = Box | Cylinder | House


def _wall_box(
    cx: float, cy: float, length: float, axis: str, thickness: float, z0: float, z1: float,
    name: str,
) -> Box:
    half = (length / 2, thickness / 2) if axis == "x" else (thickness / 2, length / 2)
    return Box(
        center=(cx, cy, (z0 + z1) / 2), half_extents=(half[0], half[1], (z1 - z0) / 2), name=name
    )


def _to_local(offset: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1], offset[2]])


def primitive_obstacles(obstacles: tuple[Obstacle, ...]) -> tuple[Box | Cylinder, ...]:
    """Obstacles with every house expanded into its wall boxes."""
    result: list[Box | Cylinder] = []
    for obstacle in obstacles:
        result.extend(obstacle.to_boxes() if isinstance(obstacle, House) else (obstacle,))
    return tuple(result)


@dataclass(frozen=True)
class WaypointMotion:
    """An actor walking a scripted path: waypoints (world, m), speed per leg, pause per point."""

    waypoints: tuple[Vec3, ...]
    speeds_m_s: tuple[float, ...] = (1.0,)
    pauses_s: tuple[float, ...] = (0.0,)
    loop: bool = False
    start_time_s: float = 0.0


@dataclass(frozen=True)
class RandomMotion:
    """An unpredictable actor: a seeded random walk inside a region, avoiding obstacles."""

    region_min_xy: Vec2
    region_max_xy: Vec2
    speed_m_s: float = 1.0
    start_xy: Vec2 | None = None


@dataclass(frozen=True)
class ActorSpec:
    """A human-sized subject: body radius and height (m) and how it moves."""

    name: str
    motion: WaypointMotion | RandomMotion
    radius_m: float = 0.25
    height_m: float = 1.8
    color: tuple[float, float, float, float] = (0.85, 0.35, 0.25, 1.0)


def subject_start(actor: ActorSpec) -> Vec3 | None:
    """Where an actor stands at time 0 (world, m): its first waypoint, or a random walker's
    `start_xy` at half its height; None for a random walker without one."""
    motion = actor.motion
    if isinstance(motion, WaypointMotion):
        return motion.waypoints[0]
    if motion.start_xy is not None:
        return (motion.start_xy[0], motion.start_xy[1], actor.height_m / 2)
    return None


@dataclass(frozen=True)
class FramingTarget:
    """Where a subject should appear: pixel (u, v) in the image, camera distance (m), weights."""

    subject: int
    pixel: Vec2
    distance_m: float
    image_weight: float = 1.0
    distance_weight: float = 1.0


@dataclass(frozen=True)
class OrbitPath:
    """A circle around the subject in its frame (`cinema_env.subject_rails`): radius (m),
    height above the subject's estimated position (m), angular speed (rad/s, >= 0), direction
    ("ccw" counter-clockwise seen from above, "cw") and the bearing at time 0 (rad in the
    subject frame: 0 ahead of the subject, pi/2 on its left)."""

    radius_m: float
    height_m: float
    angular_speed_rad_s: float
    direction: Literal["ccw", "cw"] = "ccw"
    start_bearing_rad: float = math.pi


@dataclass(frozen=True)
class FollowPath:
    """A fixed offset in the subject frame (m): behind the subject (along -x), beside it (+y,
    its left) and above its estimated position (+z)."""

    behind_m: float
    beside_m: float = 0.0
    above_m: float = 0.0


@dataclass(frozen=True)
class FramePath:
    """A polyline in the subject frame (m, x ahead, y left, z up). With `speed_m_s` > 0 a
    reveal: the drone's reference point travels the path at that speed (m/s) from
    `start_time_s` (s) on and stops at its end; with 0 the whole polyline is the rail and the
    drone moves along it by its progress weight beta, as on a world rail."""

    points: tuple[Vec3, ...]
    speed_m_s: float = 0.0
    start_time_s: float = 0.0


@dataclass(frozen=True)
class SubjectRail:
    """A rail given in subject `subject`'s frame and re-placed every control step.

    The frame's origin is the subject's Kalman estimate; its x axis is the subject's smoothed
    heading (`axes` "heading") or world east (`axes` "world", the frame only translates);
    `initial_heading_rad` is the heading until the subject has walked (world yaw, rad).
    """

    subject: int
    path: OrbitPath | FollowPath | FramePath
    axes: Literal["heading", "world"] = "heading"
    initial_heading_rad: float = 0.0


@dataclass(frozen=True)
class Shot:
    """One drone's shot: the virtual rail's points (world, m), progress weight beta, framing,
    and the visibility cost it plans with ("image", "paper" for eq. 10, None: the weights').

    With `subject_rail` the rail moves with a subject and `rail_points` is that rail as placed
    at time 0 (from the subject's start and the initial heading).
    """

    rail_points: tuple[Vec3, ...]
    framing: tuple[FramingTarget, ...]
    beta: float = 0.0
    visibility: str | None = None
    subject_rail: SubjectRail | None = None


@dataclass(frozen=True)
class DroneSpec:
    """A camera drone's start pose (world position m, yaw rad, gimbal pitch rad), shot and
    digital zoom (`cinema_env.zoom.ZoomSpec`; None: a fixed lens at the widest setting)."""

    name: str
    start_position: Vec3
    shot: Shot
    start_yaw_rad: float = 0.0
    start_gimbal_pitch_rad: float = 0.0
    zoom: ZoomSpec | None = None


@dataclass(frozen=True)
class SensorNoise:
    """Measurement noise: mocap-like actor positions (m) and mocap-like drone poses.

    The drones' poses (position m, attitude rad) are measured `drone_pose_rate_hz` times a
    second with the given standard deviations and filtered by
    `cinema_env.drone_estimator.DroneStateEstimator`, whose estimate is the drone state every
    policy observes; with both at 0 the observation holds the true state (no filter runs).
    """

    actor_position_std_m: float = 0.02
    drone_position_std_m: float = 0.0
    drone_attitude_std_rad: float = 0.0
    drone_pose_rate_hz: float = 100.0

    @property
    def drone_poses_noisy(self) -> bool:
        """True when the drones' poses are measured with noise (the estimator runs)."""
        return self.drone_position_std_m > 0 or self.drone_attitude_std_rad > 0


@dataclass(frozen=True)
class RailChange:
    """At `time_s`, drone `drone` gets a new rail (world points, m)."""

    time_s: float
    drone: int
    rail_points: tuple[Vec3, ...]


@dataclass(frozen=True)
class FramingChange:
    """At `time_s`, drone `drone` gets new framing targets (this is also a subject refocus)."""

    time_s: float
    drone: int
    framing: tuple[FramingTarget, ...]


@dataclass(frozen=True)
class BetaChange:
    """At `time_s`, drone `drone` switches its rail progress weight beta."""

    time_s: float
    drone: int
    beta: float


TimedEvent = RailChange | FramingChange | BetaChange


@dataclass(frozen=True)
class FlightVolume:
    """The box a drone must stay in (world, m); leaving it ends the episode."""

    min_corner: Vec3 = (-20.0, -20.0, 0.0)
    max_corner: Vec3 = (20.0, 20.0, 8.0)

    def contains(self, point: np.ndarray) -> bool:
        p = np.asarray(point, dtype=float)
        return bool(np.all(p >= self.min_corner) and np.all(p <= self.max_corner))


@dataclass(frozen=True)
class Scenario:
    """A complete shot: world, actors, drones with their shots, timing, noise and events."""

    name: str
    drones: tuple[DroneSpec, ...]
    actors: tuple[ActorSpec, ...]
    obstacles: tuple[Obstacle, ...] = ()
    duration_s: float = 20.0
    control_hz: float = 30.0
    physics_hz: float = 240.0
    flight_volume: FlightVolume = field(default_factory=FlightVolume)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    events: tuple[TimedEvent, ...] = ()
    description: str = ""

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.physics_hz / self.control_hz)
