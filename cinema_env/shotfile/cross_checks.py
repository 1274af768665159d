"""The checks across a shot file: what no single value can check by itself.

`cross_check` takes a parsed `cinema_env.scene.Scenario` and lists every problem as a (field
path, what is wrong) pair, paths written as in the file: rails (their lengths against
`cinema_env.shotfile.limits`, their points inside the flight volume, at least two distinct),
subject-relative rails and framing (subject indices), whole physics steps per control step,
obstacles the planner models, drone starts clear of obstacles and inside the flight volume,
actors' walks and random regions (a free point), events (drone indices, times inside the
shot). Positions world ENU (m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from cinema_env.actors import RANDOM_WALK_CLEARANCE_M
from cinema_env.model import DEFAULT_PARAMS
from cinema_env.obstacles import UnmodelledObstacleError, planner_primitives
from cinema_env.rails import RailError, VirtualRail
from cinema_env.scene import (
    BetaChange,
    FlightVolume,
    FramingChange,
    FramingTarget,
    RailChange,
    RandomMotion,
    Scenario,
    Vec3,
    WaypointMotion,
    primitive_obstacles,
)
from cinema_env.shotfile import limits

Problem = tuple[str, str]
"""(field path or "line N", what is wrong)."""

_DRONE_MARGIN_M = DEFAULT_PARAMS.bounding_radius_m
"""A drone must start at least its bounding radius (m) away from every obstacle."""
_FREE_GRID = 16
"""Points per side of the grid on which a random walk's region must have a free point."""
_EVENT_KEYS: dict[type, str] = {
    RailChange: "rail_change", FramingChange: "framing_change", BetaChange: "beta_change",
}


def cross_check(scenario: Scenario) -> list[Problem]:
    """Every problem that involves more than one value of a parsed scenario."""
    problems = _subject_rail_problems(scenario) or _rail_length_problems(scenario)
    if problems:  # (building such rails is what the limits exist to avoid)
        return problems
    ratio = scenario.physics_hz / scenario.control_hz
    if ratio < 1 or not math.isclose(ratio, round(ratio), abs_tol=1e-9):
        problems.append((
            "control_hz",
            f"physics_hz / control_hz = {scenario.physics_hz:g} / {scenario.control_hz:g} = "
            f"{ratio:g} must be a whole number of physics steps per control step",
        ))
    unmodelled = _unmodelled_obstacle_problems(scenario)
    if unmodelled:  # (the checks below need every obstacle's geometry)
        return problems + unmodelled
    obstacles = primitive_obstacles(scenario.obstacles)
    volume = scenario.flight_volume
    n_actors, n_drones = len(scenario.actors), len(scenario.drones)
    for i, drone in enumerate(scenario.drones):
        where = f"drones[{i}].start_position"
        start = np.asarray(drone.start_position)
        on_rail = drone.start_position == drone.shot.rail_points[0]
        note = " (the rail's first point)" if on_rail else ""
        if not volume.contains(start):
            problems.append((where, f"{drone.start_position}{note} {_outside(volume)}"))
        for obstacle in obstacles:
            if obstacle.contains(start, _DRONE_MARGIN_M):
                problems.append((
                    where,
                    f"{drone.start_position}{note} is inside obstacle {obstacle.name!r} "
                    f"(grown by the drone's {_DRONE_MARGIN_M} m radius)",
                ))
        relative = drone.shot.subject_rail is not None
        problems += _rail_problems(
            f"drones[{i}].shot.{'subject_rail' if relative else 'rail'}", drone.shot.rail_points,
            volume, " at time 0" if relative else "",
        )
        problems += _framing_problems(f"drones[{i}].shot.framing", drone.shot.framing, n_actors)
        if drone.zoom is not None:
            problems += [(f"drones[{i}].zoom.{name}", why) for name, why in drone.zoom.check()]
    for i, actor in enumerate(scenario.actors):
        motion = actor.motion
        where = f"actors[{i}].motion"
        if isinstance(motion, WaypointMotion):
            problems += _waypoint_problems(where, motion)
            points = [(f"{where}.waypoints[{k}]", p) for k, p in enumerate(motion.waypoints)]
        elif isinstance(motion, RandomMotion) and motion.start_xy is not None:
            x, y = motion.start_xy
            points = [(f"{where}.start_xy", (x, y, actor.height_m / 2))]
        else:
            points = []
            if isinstance(motion, RandomMotion) and not _has_free_point(
                motion, obstacles, actor.radius_m + RANDOM_WALK_CLEARANCE_M
            ):
                problems.append((where, (
                    f"the walking region {motion.region_min_xy} .. {motion.region_max_xy} has "
                    f"no point clear of the obstacles (on a {_FREE_GRID} x {_FREE_GRID} grid)"
                )))
        for path, point in points:
            for obstacle in obstacles:
                if obstacle.contains(np.asarray(point), actor.radius_m):
                    problems.append((path, f"{point} is inside obstacle {obstacle.name!r}"))
    for k, event in enumerate(scenario.events):
        where = f"events[{k}]"
        if not 0 <= event.time_s <= scenario.duration_s:
            problems.append((
                f"{where}.time_s",
                f"{_EVENT_KEYS[type(event)]} at {event.time_s:g} s is outside the shot "
                f"[0, {scenario.duration_s:g}] s",
            ))
        if event.drone >= n_drones:
            problems.append((
                f"{where}.drone", f"drone index {event.drone} does not exist (drones: {n_drones})"
            ))
        if isinstance(event, RailChange):
            problems += _rail_problems(f"{where}.rail", event.rail_points, volume)
        elif isinstance(event, FramingChange):
            problems += _framing_problems(f"{where}.framing", event.framing, n_actors)
    return problems


def _unmodelled_obstacle_problems(scenario: Scenario) -> list[Problem]:
    """Every obstacle the MPCC has no signed distance for (`planner_primitives`), by index and
    name: a shot the planner would fly blind into must not load."""
    problems: list[Problem] = []
    for i, obstacle in enumerate(scenario.obstacles):
        try:
            planner_primitives((obstacle,))
        except UnmodelledObstacleError as error:
            problems.append((f"obstacles[{i}]", str(error)))
    return problems


def _rail_length_problems(scenario: Scenario) -> list[Problem]:
    """Rails longer than `limits.MAX_RAIL_LENGTH_M`, or all of them where their summed length
    passes `limits.MAX_TOTAL_RAIL_LENGTH_M` (polylines: no rail is built)."""
    rails = [(f"drones[{i}].shot.rail", d.shot.rail_points) for i, d in enumerate(scenario.drones)]
    rails += [(f"events[{k}].rail", e.rail_points) for k, e in enumerate(scenario.events)
              if isinstance(e, RailChange)]
    lengths = [(where, float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()))
               for where, points in rails]
    problems = [
        (where, f"a rail {length:.6g} m long (at most {limits.MAX_RAIL_LENGTH_M:g} m)")
        for where, length in lengths if length > limits.MAX_RAIL_LENGTH_M
    ]
    total = sum(length for _, length in lengths)
    if not problems and total > limits.MAX_TOTAL_RAIL_LENGTH_M:
        problems.append(("", f"the rails are {total:.6g} m long together (at most "
                             f"{limits.MAX_TOTAL_RAIL_LENGTH_M:g} m)"))
    return problems


def _rail_problems(where: str, points: tuple[Vec3, ...], volume: FlightVolume,
                   when: str = "") -> list[Problem]:
    """A rail that cannot be built, or its points outside the volume (`when`: " at time 0"
    for a subject-relative rail's first placement, whose points are samples: the first
    outside one is named)."""
    try:
        VirtualRail(np.asarray(points, dtype=float))
    except RailError as error:
        return [(where, str(error))]
    outside = [k for k, p in enumerate(points) if not volume.contains(np.asarray(p))]
    if when and outside:
        point = tuple(round(v, 3) for v in points[outside[0]])
        return [(where, f"the rail{when} passes {point}, {_outside(volume)}")]
    return [(f"{where}[{k}]", f"rail point {points[k]} {_outside(volume)}") for k in outside]


def _subject_rail_problems(scenario: Scenario) -> list[Problem]:
    """Subject-relative rails naming a subject that does not exist, or one whose start (where
    the rail is first placed) is unknown."""
    problems: list[Problem] = []
    n_actors = len(scenario.actors)
    for i, drone in enumerate(scenario.drones):
        rail = drone.shot.subject_rail
        if rail is None:
            continue
        where = f"drones[{i}].shot.subject_rail.subject"
        if rail.subject >= n_actors:
            problems.append((where, f"subject index {rail.subject} does not exist "
                                    f"(actors: {n_actors})"))
        elif not drone.shot.rail_points:
            problems.append((where, (
                f"subject {rail.subject} walks randomly from an unknown start: give its "
                "motion a start_xy (the rail is first placed at the subject's start)"
            )))
    return problems


def _framing_problems(
    where: str, framing: tuple[FramingTarget, ...], n_actors: int
) -> list[Problem]:
    return [
        (f"{where}[{j}].subject",
         f"subject index {target.subject} does not exist (actors: {n_actors})")
        for j, target in enumerate(framing)
        if target.subject >= n_actors
    ]


def _has_free_point(motion: RandomMotion, obstacles: Sequence[Any], margin_m: float) -> bool:
    """Whether the region's centre or a point of a grid over it is clear of every obstacle
    (grown by `margin_m`), where a random walk could start."""
    (x0, y0), (x1, y1) = motion.region_min_xy, motion.region_max_xy
    grid = [((x0 + x1) / 2, (y0 + y1) / 2)] + [
        (x0 + (x1 - x0) * (i + 0.5) / _FREE_GRID, y0 + (y1 - y0) * (j + 0.5) / _FREE_GRID)
        for i in range(_FREE_GRID) for j in range(_FREE_GRID)
    ]
    return any(
        not any(o.contains_xy(np.array(xy), margin_m) for o in obstacles) for xy in grid
    )


def _waypoint_problems(where: str, motion: WaypointMotion) -> list[Problem]:
    problems: list[Problem] = []
    n = len(motion.waypoints)
    closed = motion.loop and n > 1
    n_legs = n if closed else n - 1
    for leg in range(n_legs):
        a, b = motion.waypoints[leg], motion.waypoints[(leg + 1) % n]
        if math.dist(a, b) == 0:
            problems.append((
                f"{where}.waypoints[{(leg + 1) % n}]",
                f"repeats waypoint {leg}: a leg of zero length",
            ))
    for key, values, count in (
        ("speeds_m_s", motion.speeds_m_s, max(n_legs, 1)),
        ("pauses_s", motion.pauses_s, n),
    ):
        if len(values) not in (1, count):
            problems.append((
                f"{where}.{key}", f"needs 1 value or {count} (got {len(values)})"
            ))
    return problems


def _outside(volume: FlightVolume) -> str:
    return f"is outside the flight volume {volume.min_corner} .. {volume.max_corner}"
