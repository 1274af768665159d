"""Rails given in a subject's frame (orbit, follow, reveal, any polyline), re-placed every step.

The subject frame (docs/math.md, "Subject-relative rails"): origin o at the subject's Kalman
estimate (world ENU, m); x axis the subject's heading psi (world yaw, rad) turned about the
world z axis, y its left, z world up. The heading is the direction of the Kalman velocity
low-passed with time constant `HEADING_TIME_CONSTANT_S`; while that smoothed horizontal
velocity is slower than `STILL_SPEED_M_S` (a subject standing still, or turning on the spot)
the heading holds its last value, and before the subject has walked it is the rail's
`initial_heading_rad`. A rail with
``axes: world`` keeps psi = 0: its frame only translates.

A rail's path is a curve c(sigma) in that frame, sigma its arc length (m), and a reference
sigma_ref(t) (s since the shot started) where the drone should be:

- orbit: c(sigma) = (r cos a, r sin a, h), a = a0 + d sigma / r (d = +1 ccw, -1 cw), and
  sigma_ref = r omega t;
- follow: c(sigma) = (-behind + sigma, beside, above) for sigma <= 0, sigma_ref = 0;
- reveal: the polyline by arc length (before its start and after its end: its first and last
  segments extended), sigma_ref = speed (t - t0) clamped to [0, path length];
- polyline without speed: the whole polyline, no reference (beta moves the drone along it).

A timed rail is where its reference point will be, predicted over the coming seconds: with the
subject moving on at its Kalman velocity v and the heading held,

    w(tau) = o + v (tau - t) + R_z(psi) c(sigma_ref(tau)) + u (tau - t) e,

sampled every `TIME_STEP_S` of absolute time tau from tau_0 = WINDOW_STEP_S floor(t /
WINDOW_STEP_S) - BEHIND_S to tau_0 + BEHIND_S + AHEAD_S + WINDOW_STEP_S (so between window
steps a rail point keeps its time, and the planner's warm start its meaning). The last term
keeps a rail whose reference stands still (a follow behind a subject at rest) a line through it:
u = max(0, MIN_RAIL_SPEED_M_S - |w'(t)|) along e, the direction of w'(t) (or of the path's
tangent where w'(t) = 0). The drone should be at w(t), theta_ref along the rail. Its progress
weight is set every step (`progress_weight`) so that the rail speed the cost asks for,
beta / (2 q_theta_dot) (the optimum of -beta theta_dot + q_theta_dot theta_dot^2), is the
reference's speed |w'(t)| plus (theta_ref - theta*) / CATCH_UP_TIME_S: a drone behind its
reference is asked to catch up, one ahead to wait (beta >= 0, so at most to stop). Because the
rail is the reference's predicted path, the planner's constant-velocity prediction of the
subject and its motion along the rail agree over its horizon.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cinema_env.observation import ObservationLayout
from cinema_env.rails import VirtualRail
from cinema_env.scene import FollowPath, FramePath, OrbitPath, SubjectRail

BEHIND_S = 1.0
"""How much of the reference's past (s) a timed rail keeps behind it."""
AHEAD_S = 3.0
"""How much of the reference's predicted future (s) a timed rail holds (more than the
planner's horizon)."""
WINDOW_STEP_S = 0.5
"""A timed rail's window of time moves on in steps of this (s)."""
TIME_STEP_S = 0.1
"""Spacing (s) of a timed rail's samples."""
MIN_RAIL_SPEED_M_S = 0.5
"""A timed rail's samples are at least this fast (m/s) apart, so that it has a length where
its reference stands still."""
CATCH_UP_TIME_S = 1.0
"""A drone d metres behind its reference along the rail is asked for d / this (m/s) more
than the reference's speed."""
HEADING_TIME_CONSTANT_S = 1.0
"""Time constant (s) of the low-pass filter on the subject's velocity that gives its heading."""
STILL_SPEED_M_S = 0.3
"""Below this smoothed horizontal speed (m/s) the heading holds its last value."""


def rotation_z(heading_rad: float) -> np.ndarray:
    """R_z(psi) (3, 3): subject-frame vectors into world axes."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _polyline_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (n,) of a polyline's vertices (n, 3)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def path_length(path: FramePath) -> float:
    """Arc length (m) of a polyline path."""
    return float(_polyline_lengths(np.asarray(path.points, dtype=float))[-1])


def path_points(path: OrbitPath | FollowPath | FramePath, sigma: np.ndarray) -> np.ndarray:
    """c(sigma) (n, 3), subject frame (m), for arc lengths sigma (n,) (m)."""
    sigma = np.asarray(sigma, dtype=float)
    if isinstance(path, OrbitPath):
        sign = 1.0 if path.direction == "ccw" else -1.0
        angle = path.start_bearing_rad + sign * sigma / path.radius_m
        return np.stack([
            path.radius_m * np.cos(angle), path.radius_m * np.sin(angle),
            np.full_like(sigma, path.height_m),
        ], axis=1)
    if isinstance(path, FollowPath):
        offset = np.array([-path.behind_m, path.beside_m, path.above_m])
        return offset + np.outer(sigma, [1.0, 0.0, 0.0])
    vertices = np.asarray(path.points, dtype=float)
    lengths = _polyline_lengths(vertices)
    first = (vertices[1] - vertices[0]) / max(lengths[1] - lengths[0], 1e-12)
    last = (vertices[-1] - vertices[-2]) / max(lengths[-1] - lengths[-2], 1e-12)
    inside = np.stack([np.interp(sigma, lengths, vertices[:, a]) for a in range(3)], axis=1)
    before = vertices[0] + np.outer(np.minimum(sigma, 0.0), first)
    after = vertices[-1] + np.outer(np.maximum(sigma - lengths[-1], 0.0), last)
    return np.where((sigma < 0.0)[:, None], before,
                    np.where((sigma > lengths[-1])[:, None], after, inside))


def path_tangent(path: OrbitPath | FollowPath | FramePath, sigma: float) -> np.ndarray:
    """dc/dsigma (3,) at `sigma` (m), subject frame (unit length), by central difference."""
    step = 1e-4
    ahead, behind = path_points(path, np.array([sigma + step, sigma - step]))
    return (ahead - behind) / (2 * step)


def reference_rate(path: OrbitPath | FollowPath | FramePath, time_s: float) -> float:
    """d sigma_ref / dt (m/s) at `time_s` (s): 0 where the reference stands (a follow, a reveal
    before its start or at its end)."""
    if isinstance(path, OrbitPath):
        return path.radius_m * path.angular_speed_rad_s
    if isinstance(path, FramePath) and path.speed_m_s > 0:
        moving = path.start_time_s <= time_s and path.speed_m_s * (
            time_s - path.start_time_s) < path_length(path)
        return path.speed_m_s if moving else 0.0
    return 0.0


def reference_sigma(path: OrbitPath | FollowPath | FramePath, time_s: float) -> float | None:
    """sigma_ref(t) (m) at `time_s` (s since the shot started); None for a polyline without a
    speed (no reference: the whole polyline is the rail)."""
    if isinstance(path, OrbitPath):
        return path.radius_m * path.angular_speed_rad_s * time_s
    if isinstance(path, FollowPath):
        return 0.0
    if path.speed_m_s <= 0:
        return None
    travelled = path.speed_m_s * max(time_s - path.start_time_s, 0.0)
    return min(travelled, path_length(path))


def reference_velocity(rail: SubjectRail, time_s: float, velocity: np.ndarray,
                       heading_rad: float) -> np.ndarray:
    """w'(t) (3,) (m/s, world): the subject's velocity (3,) plus the reference's motion in the
    subject frame."""
    sigma = reference_sigma(rail.path, time_s)
    rate = reference_rate(rail.path, time_s)
    tangent = rotation_z(heading_rad) @ path_tangent(rail.path, 0.0 if sigma is None else sigma)
    return np.asarray(velocity, dtype=float) + rate * tangent


def world_rail(rail: SubjectRail, time_s: float, position: np.ndarray, velocity: np.ndarray,
               heading_rad: float) -> tuple[np.ndarray, float | None, float]:
    """The rail placed at `time_s` (s since the shot started) for a subject at `position` (3,)
    (m) moving at `velocity` (3,) (m/s) with heading `heading_rad` (world yaw, rad): its world
    points (n, 3) (m), theta_ref (m along it; None for an untimed polyline) and |w'(t)| (m/s)
    (see the module docstring)."""
    rotation = rotation_z(heading_rad)
    origin = np.asarray(position, dtype=float)
    sigma = reference_sigma(rail.path, time_s)
    if sigma is None:
        assert isinstance(rail.path, FramePath)
        return origin + np.asarray(rail.path.points, dtype=float) @ rotation.T, None, 0.0
    first = WINDOW_STEP_S * math.floor(time_s / WINDOW_STEP_S + 1e-9) - BEHIND_S
    count = round((BEHIND_S + AHEAD_S + WINDOW_STEP_S) / TIME_STEP_S) + 1
    times = first + TIME_STEP_S * np.arange(count)
    sigmas = np.array([reference_sigma(rail.path, float(tau)) or 0.0 for tau in times])
    ahead = times - time_s
    velocity_ref = reference_velocity(rail, time_s, velocity, heading_rad)
    speed = float(np.linalg.norm(velocity_ref))
    direction = (velocity_ref / speed if speed > 1e-6
                 else rotation @ path_tangent(rail.path, sigma))
    drift = max(MIN_RAIL_SPEED_M_S - speed, 0.0)
    points = (origin + np.outer(ahead, np.asarray(velocity, dtype=float) + drift * direction)
              + path_points(rail.path, sigmas) @ rotation.T)
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(chords)])
    theta_ref = float(np.interp((time_s - first) / TIME_STEP_S, np.arange(count), arc))
    return points, theta_ref, speed


def initial_rail_points(rail: SubjectRail, subject_start: Sequence[float]) -> np.ndarray:
    """The rail as placed at time 0 (n, 3) (world, m): the subject standing at
    `subject_start` (3,) (world, m) with the initial heading (or world axes)."""
    heading = rail.initial_heading_rad if rail.axes == "heading" else 0.0
    return world_rail(rail, 0.0, np.asarray(subject_start, dtype=float), np.zeros(3), heading)[0]


def reference_point(rail: SubjectRail, subject_start: Sequence[float]) -> np.ndarray:
    """Where the drone of a timed rail should be at time 0 (3,) (world, m); the first point of
    an untimed polyline."""
    heading = rail.initial_heading_rad if rail.axes == "heading" else 0.0
    sigma = reference_sigma(rail.path, 0.0)
    local = path_points(rail.path, np.array([0.0 if sigma is None else sigma]))[0]
    return np.asarray(subject_start, dtype=float) + rotation_z(heading) @ local


def progress_weight(theta_ref_m: float, theta_star_m: float, speed_m_s: float,
                    theta_dot_weight: float) -> float:
    """The beta (>= 0) whose asked-for rail speed beta / (2 q) (q = `theta_dot_weight`,
    1/(m/s)^2) is `speed_m_s` (the reference's speed along the rail, m/s) plus
    (theta_ref - theta*) / CATCH_UP_TIME_S (m along the rail)."""
    asked = speed_m_s + (theta_ref_m - theta_star_m) / CATCH_UP_TIME_S
    return 2.0 * theta_dot_weight * max(asked, 0.0)


class SubjectHeading:
    """A subject's heading (world yaw, rad) from its Kalman velocity, low-passed; held while the
    smoothed horizontal speed is below `STILL_SPEED_M_S`."""

    def __init__(self, initial_heading_rad: float) -> None:
        self.initial_heading_rad = float(initial_heading_rad)
        self.heading_rad = self.initial_heading_rad
        self._smoothed = np.zeros(2)

    def reset(self) -> None:
        """Back to the initial heading and a subject at rest."""
        self.heading_rad = self.initial_heading_rad
        self._smoothed = np.zeros(2)

    def update(self, velocity: np.ndarray, dt_s: float) -> float:
        """Fold in the Kalman velocity (3,) (m/s, world) over `dt_s` (s); the heading (rad)."""
        gain = 1.0 - math.exp(-max(dt_s, 0.0) / HEADING_TIME_CONSTANT_S)
        self._smoothed += gain * (np.asarray(velocity, dtype=float)[:2] - self._smoothed)
        vx, vy = self._smoothed.tolist()
        if math.hypot(vx, vy) >= STILL_SPEED_M_S:
            self.heading_rad = math.atan2(vy, vx)
        return self.heading_rad


def subject_estimates(layout: ObservationLayout, row: np.ndarray) -> np.ndarray:
    """Every subject's Kalman estimate (K, 6) (position m and velocity m/s, world) read back
    from one drone's observation row (its relative positions plus its own position)."""
    fields = layout.split(row)
    estimates = fields["subjects"].copy()
    estimates[:, 0:3] += fields["position"]
    return estimates


class MovableShot(Protocol):
    """A drone's live shot as `cinema_env.shot_tracker.ShotState` keeps it."""

    rail: VirtualRail
    beta: float


class SubjectRailTracker:
    """Every drone's subject-relative rail (None: a world rail), re-placed each control step.

    `rails(time_s, estimates, dt_s)` takes the subjects' Kalman estimates (K, 6) valid at
    `time_s` (s since the shot started) and the time `dt_s` (s) since the last call, and gives
    a `PlacedRail` for every drone that has a subject-relative rail.
    """

    def __init__(self, rails: Sequence[SubjectRail | None]) -> None:
        self.specs = tuple(rails)
        self._moving: list[tuple[int, SubjectRail, SubjectHeading]] = []
        self.reset()

    def __bool__(self) -> bool:
        return bool(self._moving)

    def reset(self) -> None:
        """Every drone's subject-relative rail as the shot gives it, headings at their initial
        values."""
        self._moving = [
            (i, rail, SubjectHeading(rail.initial_heading_rad))
            for i, rail in enumerate(self.specs) if rail is not None
        ]

    def release(self, drone: int) -> None:
        """Drone `drone` flies a world rail from now on (a live rail edit), until `reset`."""
        self._moving = [entry for entry in self._moving if entry[0] != drone]

    def rails(self, time_s: float, estimates: np.ndarray, dt_s: float) -> list[PlacedRail]:
        """Every subject-relative rail placed at `time_s` (see the class docstring)."""
        result = []
        for drone, rail, heading in self._moving:
            position, velocity = estimates[rail.subject, 0:3], estimates[rail.subject, 3:6]
            psi = heading.update(velocity, dt_s) if rail.axes == "heading" else 0.0
            points, theta_ref, speed = world_rail(rail, time_s, position, velocity, psi)
            result.append(PlacedRail(drone, points, theta_ref, speed))
        return result


@dataclass(frozen=True)
class PlacedRail:
    """A subject-relative rail as placed for one control step: the drone, its world points
    (n, 3) (m), where its reference lies along it (m; None for an untimed polyline) and the
    reference's speed along it (m/s: the path's rate plus the subject's velocity along the
    rail's tangent there)."""

    drone: int
    points: np.ndarray
    theta_ref_m: float | None
    speed_m_s: float


def move_subject_rails(
    tracker: SubjectRailTracker, shots: Sequence[MovableShot], positions: np.ndarray,
    thetas: np.ndarray, time_s: float, estimates: np.ndarray, dt_s: float,
    theta_dot_weights: Sequence[float],
) -> None:
    """Re-place every subject-relative rail of `shots` for the control time `time_s` (s).

    `estimates` (K, 6): the subjects' Kalman estimates `dt_s` (s) before `time_s`, predicted to
    it with their velocities (the filters' prior). Each moved rail's theta* (in `thetas` (M,),
    m) is re-projected from the drone's observed position (`positions` (M, 3), m) by a global
    search, as a live rail edit does, and a timed rail's beta set by `progress_weight` with
    the shot's theta_dot weight (`theta_dot_weights` (M,), 1/(m/s)^2).
    """
    predicted = np.array(estimates, dtype=float)
    predicted[:, 0:3] += dt_s * predicted[:, 3:6]
    for placed in tracker.rails(time_s, predicted, dt_s):
        shot = shots[placed.drone]
        shot.rail = VirtualRail(placed.points)
        theta = shot.rail.closest_theta(positions[placed.drone])
        thetas[placed.drone] = theta
        if placed.theta_ref_m is not None:
            shot.beta = progress_weight(placed.theta_ref_m, theta, placed.speed_m_s,
                                        theta_dot_weights[placed.drone])
