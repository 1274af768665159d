"""The rails of procedural shots, by kind: beside the path, follow, orbit, along a wall.

`cinema_env.procedural` draws one kind per drone (`KINDS`, probabilities in its
`GeneratorRanges.kind_probabilities`) and asks this module for the drone's shot:

- ``beside``: a world rail beside the subject's path at a lateral offset and height, framing
  at the distance the rail gives, beta 0 or 0.1 (the generator's original kind; built in
  `cinema_env.procedural`);
- ``follow``: a subject rail (``subject_rail: {type: follow}``) a random distance behind,
  beside (either side) and above the subject, carried along by its estimate;
- ``orbit``: a subject rail (``subject_rail: {type: orbit}``) circling the subject at a random
  radius, height above its centre, tangential speed, direction and start bearing;
- ``wall``: a world rail beside the path with beta 0 and a yawed box wall behind it (one box
  per rail segment) at a small clearance; the framing distance lies beyond the wall, so only
  the obstacle rows hold the drone on the rail's side.

For a subject rail the drone's reference (where the rail wants it) is sampled over the take
from the actor's own walk (`cinema_env.actors.WaypointWalker`) with the heading held while the
actor stands: the sampled polyline bounds the flight volume and keeps obstacles clear of
where the drone flies.

Units: m, s, m/s, degrees in documents as in the shot files; world ENU.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cinema_env.actors import WaypointWalker
from cinema_env.subject_rails import STILL_SPEED_M_S, rotation_z

KINDS = ("beside", "follow", "orbit", "wall")
"""The kinds of drone shot the generator draws."""
SUBJECT_RAIL_KINDS = ("follow", "orbit")
"""The kinds whose rail moves with the subject."""
WALL_PREFIX = "wall_"
"""Name prefix of the boxes that form a ``wall`` drone's wall."""
SAMPLE_STEP_S = 0.25
"""Spacing (s) of a subject rail's sampled reference."""


def uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    """A uniform draw from the closed range `bounds`."""
    return float(rng.uniform(bounds[0], bounds[1]))


def rounded(values: np.ndarray | list[float]) -> list[float]:
    """Values rounded to mm (as a document holds them)."""
    return [round(float(v), 3) for v in values]


@dataclass
class ActorPath:
    """A generated walk: ground waypoints (P, 2) (m), per-leg speeds (m/s), per-waypoint
    pauses (s) and a start delay (s)."""

    points: np.ndarray
    speeds: list[float]
    pauses: list[float]
    start_s: float

    def walk_time_s(self) -> float:
        """The walk's length (s) at cruise speed, pauses and start delay included."""
        legs = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return self.start_s + float(np.sum(legs / np.asarray(self.speeds))) + sum(self.pauses)

    def samples(self, duration_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times (T,) (s) every `SAMPLE_STEP_S` over the take, the actor's centre (T, 3) (m)
        and its heading (T,) (rad: the walking direction, held below `STILL_SPEED_M_S`,
        the first leg's before it walks)."""
        walker = WaypointWalker(self.points, self.speeds, self.pauses,
                                start_time_s=self.start_s)
        times = np.arange(0.0, duration_s + SAMPLE_STEP_S, SAMPLE_STEP_S)
        first = self.points[1] - self.points[0]
        heading = math.atan2(first[1], first[0])
        centres, headings = [], []
        for t in times:
            velocity = walker.velocity_at(float(t))
            if math.hypot(velocity[0], velocity[1]) >= STILL_SPEED_M_S:
                heading = math.atan2(velocity[1], velocity[0])
            centres.append(walker.position_at(float(t)))
            headings.append(heading)
        return times, np.asarray(centres), np.asarray(headings)

    def first_heading_deg(self) -> float:
        """The first leg's direction (degrees, world yaw)."""
        first = self.points[1] - self.points[0]
        return math.degrees(math.atan2(first[1], first[0]))


@dataclass
class DroneRail:
    """One drone's generated rail: the document's shot keys (rail or subject_rail, beta), the
    start position (3,) (m), the framing distance (m), where the drone flies (N, 3) with the
    extra ground clearance (m) obstacles keep from the subject's path, and its wall boxes."""

    shot: dict[str, Any]
    start: np.ndarray
    distance_m: float
    flown: np.ndarray
    path_clearance_m: float = 0.0
    walls: list[dict[str, Any]] = field(default_factory=list)


def offset_polyline(points: np.ndarray, offset_m: float) -> np.ndarray:
    """`points` (P, 2) shifted by `offset_m` along each vertex's averaged right-hand normal."""
    tangents = np.diff(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    vertex_tangents = np.vstack([tangents[:1], tangents[:-1] + tangents[1:], tangents[-1:]])
    vertex_tangents /= np.linalg.norm(vertex_tangents, axis=1, keepdims=True)
    right = np.column_stack([vertex_tangents[:, 1], -vertex_tangents[:, 0]])
    return points + offset_m * right


def beside_rail(path: np.ndarray, offset_m: float, along_m: float, height_m: float,
          extension_m: float) -> np.ndarray:
    """A rail (P + 2, 3) beside `path`: offset to its right, shifted `along_m` along it and
    extended by `extension_m` at both ends, at `height_m`."""
    side = offset_polyline(path, offset_m)
    first = (side[1] - side[0]) / np.linalg.norm(side[1] - side[0])
    last = (side[-1] - side[-2]) / np.linalg.norm(side[-1] - side[-2])
    ground = np.vstack([side[0] - (extension_m - along_m) * first,
                        side[1:-1] + along_m * (first + last) / 2,
                        side[-1] + (extension_m + along_m) * last])
    return np.column_stack([ground, np.full(len(ground), height_m)])


def nearest_on_polyline(xy: np.ndarray, polyline: np.ndarray) -> tuple[np.ndarray, float]:
    """The point of `polyline` (P, 2 or 3) nearest on the ground to `xy` (2,), and that ground
    distance (m)."""
    a, b = polyline[:-1], polyline[1:]
    ab = b[:, :2] - a[:, :2]
    along = np.einsum("ij,ij->i", xy - a[:, :2], ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                                 1e-12)
    points = a + np.clip(along, 0.0, 1.0)[:, None] * (b - a)
    distances = np.linalg.norm(points[:, :2] - xy, axis=1)
    best = int(np.argmin(distances))
    return np.asarray(points[best], dtype=float), float(distances[best])


def _reference(path: ActorPath, duration_s: float,
               offsets: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """World points (T, 3) of the subject-frame offsets (T, 3) that `offsets` gives for the
    sample times (T,) (s), carried by the walk."""
    times, centres, headings = path.samples(duration_s)
    return np.stack([c + rotation_z(h) @ o for c, h, o in zip(centres, headings, offsets(times),
                                                             strict=True)])


def follow_rail(rng: np.random.Generator, subject: int, path: ActorPath, duration_s: float,
                behind_m: tuple[float, float], beside_m: tuple[float, float],
                above_m: tuple[float, float]) -> DroneRail:
    """A follow rail: behind, beside (a random side; `beside_m` its magnitude range) and above
    the subject's centre, drawn from the ranges (m)."""
    behind = uniform(rng, behind_m)
    beside = uniform(rng, beside_m) * (1.0 if rng.random() < 0.5 else -1.0)
    above = uniform(rng, above_m)
    offset = np.array([-behind, beside, above])
    flown = _reference(path, duration_s, lambda times: np.tile(offset, (len(times), 1)))
    shot = {"subject_rail": {"type": "follow", "subject": subject, "behind_m": round(behind, 3),
                             "beside_m": round(beside, 3), "above_m": round(above, 3),
                             "initial_heading_deg": round(path.first_heading_deg(), 2)}}
    return DroneRail(shot, flown[0], float(np.linalg.norm(offset)), flown)


def orbit_rail(rng: np.random.Generator, subject: int, path: ActorPath, duration_s: float,
               radius_m: tuple[float, float], height_m: tuple[float, float],
               speed_m_s: tuple[float, float]) -> DroneRail:
    """An orbit rail: radius (m), height above the subject's centre (m), tangential speed
    (m/s, so the angular speed is speed / radius), direction and start bearing drawn."""
    radius, height = uniform(rng, radius_m), uniform(rng, height_m)
    rate = uniform(rng, speed_m_s) / radius
    direction = "ccw" if rng.random() < 0.5 else "cw"
    bearing = float(rng.uniform(0.0, 360.0))
    sign = 1.0 if direction == "ccw" else -1.0

    def offsets(times: np.ndarray) -> np.ndarray:
        angle = math.radians(bearing) + sign * rate * times
        return np.column_stack([radius * np.cos(angle), radius * np.sin(angle),
                                np.full(len(times), height)])

    flown = _reference(path, duration_s, offsets)
    shot = {"subject_rail": {"type": "orbit", "subject": subject, "radius_m": round(radius, 3),
                             "height_m": round(height, 3),
                             "angular_speed_deg_s": round(math.degrees(rate), 3),
                             "direction": direction, "start_bearing_deg": round(bearing, 2),
                             "initial_heading_deg": round(path.first_heading_deg(), 2)}}
    return DroneRail(shot, flown[0], math.hypot(radius, height), flown, path_clearance_m=radius)


def wall_boxes(rail: np.ndarray, clearance_m: float, thickness_m: float, height_m: float,
               tag: str) -> list[dict[str, Any]]:
    """Box obstacles (document entries) forming a wall on the right of a rail's ground line
    (P, 3): one yawed box per rail segment, its face `clearance_m` from the segment (m),
    `thickness_m` thick, `height_m` tall, lengthened by the thickness to close the corners."""
    centre_line = offset_polyline(rail[:, :2], clearance_m + thickness_m / 2)
    boxes = []
    for j, (a, b) in enumerate(zip(centre_line[:-1], centre_line[1:], strict=True)):
        length = float(np.linalg.norm(b - a))
        yaw = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
        boxes.append({"type": "box", "name": f"{WALL_PREFIX}{tag}_{j}",
                      "center": rounded([*(a + b) / 2, height_m / 2]),
                      "half_extents": rounded([length / 2 + thickness_m / 2, thickness_m / 2,
                                               height_m / 2]),
                      "yaw_deg": round(yaw, 2)})
    return boxes


def drone_kinds(document: dict[str, Any]) -> list[str]:
    """The kind (`KINDS`) of each drone of a generated document, read from its structure: its
    subject rail's type, ``wall`` where walls of its own stand behind its rail, else
    ``beside``."""
    walls = {o["name"].split("_")[1] for o in document.get("obstacles", ())
             if o["name"].startswith(WALL_PREFIX)}
    kinds = []
    for i, drone in enumerate(document["drones"]):
        relative = drone["shot"].get("subject_rail")
        kinds.append(relative["type"] if relative else "wall" if str(i) in walls else "beside")
    return kinds
