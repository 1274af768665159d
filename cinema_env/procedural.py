"""Procedural shots: seeded random shot documents that the feasibility check accepts.

A generated shot has 1-2 actors walking copies of one random path (a random heading; a
polyline of 1-3 legs with random speeds, a chance of a pause at every inner waypoint, and a
start delay), one behind the other, and 1-4 drones on one side of the action (the 180-degree
rule of film: no camera looks at another across it), at most two per actor, each on a rail
that runs beside its subject's path at a random lateral offset and height, framing its
subject at a random pixel near the thirds with a target distance the rail can give, with
beta either 0 (the subject drives progress) or 0.1 (the rail is travelled on its own), and
0-3 obstacles (pillars and boxes) placed clear of every rail and actor path.

`shot_document(seed, drones)` is the shot as the data a YAML shot file holds (validated by the
loader like any file); `generated_scenario(seed, drones)` draws documents from the seed's
stream until one passes `cinema_env.feasibility.check_feasibility` (every drone can frame
within its tolerance with every other drone out of view) and returns it as a Scenario. The
same seed always gives the same shot. A scenario name ``generated:SEED`` or
``generated:SEED:DRONES`` names one anywhere a library name is accepted.

Units: m, s, m/s, px, degrees in the document as in the shot files; world ENU.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS
from cinema_env.scene import Scenario

GENERATED_PREFIX = "generated:"
"""Scenario names of the form ``generated:SEED[:DRONES]`` are procedural shots."""
STAGGER_PER_OFFSET = 0.6
"""A shared subject's drones stand at most this many rail offsets ahead of or behind it: each
then sees the other about 59 degrees off its optical axis, outside the 40-degree half-field."""
ACTOR_HEIGHT_M = 1.8
"""The actors' height (m): the loader's default, used to aim the start gimbal."""


@dataclass(frozen=True)
class GeneratorRanges:
    """What the generator draws from (closed ranges; m, s, m/s, px)."""

    drones: tuple[int, int] = (1, 4)
    actors: tuple[int, int] = (1, 2)
    legs: tuple[int, int] = (1, 3)
    leg_length_m: tuple[float, float] = (4.0, 8.0)
    leg_turn_deg: float = 35.0
    speed_m_s: tuple[float, float] = (0.5, 1.3)
    pause_probability: float = 0.4
    pause_s: tuple[float, float] = (0.5, 2.0)
    start_delay_s: tuple[float, float] = (0.0, 1.5)
    actor_spacing_m: tuple[float, float] = (5.0, 8.0)
    rail_offset_m: tuple[float, float] = (3.5, 6.0)
    rail_height_m: tuple[float, float] = (1.6, 3.0)
    rail_extension_m: float = 2.0
    shared_subject_stagger_m: tuple[float, float] = (2.5, 4.0)
    pixel_u_fraction: tuple[float, float] = (0.3, 0.7)
    pixel_v_fraction: tuple[float, float] = (0.35, 0.6)
    obstacles: tuple[int, int] = (0, 3)
    obstacle_clearance_m: float = 1.5
    progress_probability: float = 0.5
    progress_beta: float = 0.1
    tail_s: float = 2.0
    max_duration_s: float = 24.0

    def __post_init__(self) -> None:
        for name in ("drones", "actors", "legs"):
            lo, hi = getattr(self, name)
            if not 1 <= lo <= hi:
                raise ValueError(f"GeneratorRanges.{name} must satisfy 1 <= low <= high, got "
                                 f"{(lo, hi)}")
        if self.drones[1] > 4:
            raise ValueError(f"GeneratorRanges.drones allows at most 4, got {self.drones}")


DEFAULT_RANGES = GeneratorRanges()


def parse_generated_name(name: str) -> tuple[int, int | None] | None:
    """(seed, drones or None) of a ``generated:SEED[:DRONES]`` name; None for other names.

    Raises ValueError naming the part that is not a non-negative integer."""
    if not name.startswith(GENERATED_PREFIX):
        return None
    parts = name[len(GENERATED_PREFIX):].split(":")
    if len(parts) > 2 or not all(p.isdigit() for p in parts):
        raise ValueError(f"generated shot name {name!r}: expected generated:SEED or "
                         "generated:SEED:DRONES with non-negative integers")
    drones = int(parts[1]) if len(parts) == 2 else None
    if drones is not None and not DEFAULT_RANGES.drones[0] <= drones <= DEFAULT_RANGES.drones[1]:
        raise ValueError(f"generated shot name {name!r}: DRONES must be in "
                         f"{DEFAULT_RANGES.drones[0]}..{DEFAULT_RANGES.drones[1]}, got {drones}")
    return int(parts[0]), drones


def expand_names(names: str) -> tuple[str, ...]:
    """Comma-separated shot names with ``generated:A-B[:DRONES]`` expanded to the seeds A..B
    (inclusive); other names pass unchanged. ValueError names a malformed range."""
    result: list[str] = []
    for name in (n.strip() for n in names.split(",")):
        if not name:
            continue
        head, _, rest = name.partition(GENERATED_PREFIX)
        first, dash, tail = rest.partition("-")
        if head or not dash:
            result.append(name)
            continue
        last, _, drones = tail.partition(":")
        if not (first.isdigit() and last.isdigit() and int(first) <= int(last)):
            raise ValueError(f"seed range {name!r}: expected generated:A-B with integers A <= B")
        suffix = f":{drones}" if drones else ""
        result += [f"{GENERATED_PREFIX}{seed}{suffix}" for seed in range(int(first), int(last) + 1)]
    return tuple(result)


def compact_names(names: Sequence[str]) -> str:
    """The inverse of `expand_names`: shot names, comma-separated, with each run of
    consecutive ``generated:SEED[:DRONES]`` seeds (same DRONES) written as a range."""
    parts: list[str] = []
    run: list[int] = []
    suffix = ""

    def close() -> None:
        if run:
            parts.append(f"{GENERATED_PREFIX}{run[0]}{suffix}" if len(run) == 1
                         else f"{GENERATED_PREFIX}{run[0]}-{run[-1]}{suffix}")
            run.clear()

    for name in names:
        head, _, rest = name.partition(GENERATED_PREFIX)
        seed, _, drones = rest.partition(":")
        if head or not seed.isdigit():
            close()
            parts.append(name)
            continue
        tail = f":{drones}" if drones else ""
        if run and (tail != suffix or int(seed) != run[-1] + 1):
            close()
        suffix = tail
        run.append(int(seed))
    close()
    return ",".join(parts)


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _integer(rng: np.random.Generator, bounds: tuple[int, int]) -> int:
    return int(rng.integers(bounds[0], bounds[1] + 1))


def _round(values: np.ndarray | list[float]) -> list[float]:
    return [round(float(v), 3) for v in values]


@dataclass
class _ActorPath:
    points: np.ndarray
    """(P, 2) ground waypoints (m)."""
    speeds: list[float]
    pauses: list[float]
    start_s: float

    def walk_time_s(self) -> float:
        legs = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return self.start_s + float(np.sum(legs / np.asarray(self.speeds))) + sum(self.pauses)


def _actor_path(rng: np.random.Generator, start: np.ndarray, heading: float,
                ranges: GeneratorRanges) -> _ActorPath:
    """A polyline walked from `start` roughly along `heading` (rad), with speeds and pauses."""
    points = [start]
    direction = heading
    n_legs = _integer(rng, ranges.legs)
    for _ in range(n_legs):
        direction = heading + math.radians(rng.uniform(-ranges.leg_turn_deg, ranges.leg_turn_deg))
        length = _uniform(rng, ranges.leg_length_m)
        points.append(points[-1] + length * np.array([math.cos(direction), math.sin(direction)]))
    speeds = [_uniform(rng, ranges.speed_m_s) for _ in range(n_legs)]
    pauses = [0.0] + [
        _uniform(rng, ranges.pause_s) if rng.random() < ranges.pause_probability else 0.0
        for _ in range(n_legs - 1)
    ] + [0.0]
    return _ActorPath(np.array(points), speeds, pauses, _uniform(rng, ranges.start_delay_s))


def _offset_polyline(points: np.ndarray, offset_m: float) -> np.ndarray:
    """`points` (P, 2) shifted by `offset_m` along each vertex's averaged right-hand normal."""
    tangents = np.diff(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    vertex_tangents = np.vstack([tangents[:1], tangents[:-1] + tangents[1:], tangents[-1:]])
    vertex_tangents /= np.linalg.norm(vertex_tangents, axis=1, keepdims=True)
    right = np.column_stack([vertex_tangents[:, 1], -vertex_tangents[:, 0]])
    return points + offset_m * right


def _rail(path: np.ndarray, offset_m: float, along_m: float, height_m: float,
          extension_m: float) -> np.ndarray:
    """A rail (P + 2, 3) beside `path`: offset to its right, shifted `along_m` along it and
    extended by `extension_m` at both ends, at `height_m`."""
    side = _offset_polyline(path, offset_m)
    first = (side[1] - side[0]) / np.linalg.norm(side[1] - side[0])
    last = (side[-1] - side[-2]) / np.linalg.norm(side[-1] - side[-2])
    ground = np.vstack([side[0] - (extension_m - along_m) * first,
                        side[1:-1] + along_m * (first + last) / 2,
                        side[-1] + (extension_m + along_m) * last])
    return np.column_stack([ground, np.full(len(ground), height_m)])


def _nearest_on_polyline(xy: np.ndarray, polyline: np.ndarray) -> tuple[np.ndarray, float]:
    """The point of `polyline` (P, 2 or 3) nearest on the ground to `xy` (2,), and that ground
    distance (m)."""
    best, best_d = polyline[0], math.inf
    for a, b in zip(polyline[:-1], polyline[1:], strict=True):
        ab = b[:2] - a[:2]
        t = float(np.clip(np.dot(xy - a[:2], ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
        point = a + t * (b - a)
        d = float(np.linalg.norm(point[:2] - xy))
        if d < best_d:
            best, best_d = point, d
    return np.asarray(best, dtype=float), best_d


def _rail_point_beside(rail: np.ndarray, subject_xy: np.ndarray, along_m: float,
                       along: np.ndarray) -> np.ndarray:
    """The rail point nearest to the subject's start shifted `along_m`."""
    return _nearest_on_polyline(subject_xy + along_m * along, rail)[0]


def _segment_distance(point: np.ndarray, polyline: np.ndarray) -> float:
    """The ground distance (m) from `point` (2,) to a polyline (P, 2 or 3)."""
    return _nearest_on_polyline(point, polyline)[1]


def _obstacles(rng: np.random.Generator, keep_clear: list[np.ndarray], lo: np.ndarray,
               hi: np.ndarray, ranges: GeneratorRanges) -> list[dict[str, Any]]:
    """0-3 pillars and boxes inside [lo, hi] (ground, m), each clear of every polyline."""
    placed: list[dict[str, Any]] = []
    wanted = _integer(rng, ranges.obstacles) if ranges.obstacles[1] > 0 else 0
    for attempt in range(40 * max(wanted, 1)):
        if len(placed) >= wanted:
            break
        centre = rng.uniform(lo, hi)
        pillar = rng.random() < 0.6
        size = _uniform(rng, (0.2, 0.4)) if pillar else _uniform(rng, (0.3, 0.8))
        reach = size * (1.0 if pillar else math.sqrt(2.0))
        if any(_segment_distance(centre, line) < reach + ranges.obstacle_clearance_m
               for line in keep_clear):
            continue
        name = f"{'pillar' if pillar else 'box'}_{len(placed)}_{attempt}"
        height = _uniform(rng, (1.5, 4.0))
        if pillar:
            placed.append({"type": "cylinder", "name": name,
                           "base_center": _round([*centre, 0.0]), "radius_m": round(size, 3),
                           "height_m": round(height, 3)})
        else:
            placed.append({"type": "box", "name": name,
                           "center": _round([*centre, height / 2]),
                           "half_extents": _round([size, size, height / 2]),
                           "yaw_deg": round(float(rng.uniform(0.0, 90.0)), 2)})
        keep_clear.append(np.array([centre, centre]))
    return placed


def _aim_deg(position: np.ndarray, subject_xy: np.ndarray) -> tuple[float, float]:
    """(yaw, gimbal pitch positive down) in degrees that look from `position` at the subject's
    centre."""
    d = np.array([subject_xy[0] - position[0], subject_xy[1] - position[1],
                  ACTOR_HEIGHT_M / 2 - position[2]])
    yaw = math.degrees(math.atan2(d[1], d[0]))
    pitch = math.degrees(math.atan2(-d[2], math.hypot(d[0], d[1])))
    return round(yaw, 2), round(float(np.clip(pitch, -15.0, 80.0)), 2)


def shot_document(seed: int, drones: int | None = None,
                  ranges: GeneratorRanges = DEFAULT_RANGES) -> dict[str, Any]:
    """One random shot as shot-file data (the loader validates it); `drones` None draws the
    count from `ranges.drones`.

    Layout: every actor walks a copy of one random polyline, the k-th shifted ahead along the
    walking heading and sideways; every rail lies on the cameras' side, at one lateral line
    beside its subject's copy, and a subject's second drone is staggered ahead of the first
    (both look at it from either side of the perpendicular, at most `STAGGER_PER_OFFSET` times
    the rail offset along, so neither sits in the other's image)."""
    rng = np.random.default_rng(seed)
    n_drones = _integer(rng, ranges.drones) if drones is None else drones
    if not 1 <= n_drones <= 4:
        raise ValueError(f"drones must be in 1..4, got {n_drones}")
    n_actors = (n_drones + 1) // 2 if n_drones > 2 else min(_integer(rng, ranges.actors), n_drones)
    heading = float(rng.uniform(-math.pi, math.pi))
    along = np.array([math.cos(heading), math.sin(heading)])
    base = _actor_path(rng, np.zeros(2), heading, ranges)
    line_m = _uniform(rng, ranges.rail_offset_m)
    subjects = [i % n_actors for i in range(n_drones)]
    staggers = [_uniform(rng, ranges.shared_subject_stagger_m) for _ in range(n_actors)]
    staggers = [min(a, STAGGER_PER_OFFSET * line_m) if subjects.count(k) > 1 else 0.0
                for k, a in enumerate(staggers)]
    paths: list[_ActorPath] = []
    shift_m = 0.0
    for k in range(n_actors):
        if k:
            shift_m += staggers[k - 1] + staggers[k] + _uniform(rng, ranges.actor_spacing_m)
        lateral = _uniform(rng, (-1.0, 1.0)) if k else 0.0
        right = np.array([along[1], -along[0]])
        paths.append(_ActorPath(base.points + shift_m * along + lateral * right, base.speeds,
                                base.pauses, base.start_s))
    drone_entries: list[dict[str, Any]] = []
    rails: list[np.ndarray] = []
    seen = [0] * n_actors
    for i, subject in enumerate(subjects):
        along_m = staggers[subject] * (1.0 if seen[subject] else -1.0 if staggers[subject] else 0.0)
        seen[subject] += 1
        lateral = float(np.dot(paths[subject].points[0] - paths[0].points[0],
                               np.array([along[1], -along[0]])))
        offset = line_m - lateral
        height = _uniform(rng, ranges.rail_height_m)
        rail = _rail(paths[subject].points, offset, along_m, height, ranges.rail_extension_m)
        rails.append(rail)
        distance = math.sqrt(offset**2 + along_m**2 + (height - ACTOR_HEIGHT_M / 2) ** 2)
        start = _rail_point_beside(rail, paths[subject].points[0], along_m, along)
        yaw, pitch = _aim_deg(start, paths[subject].points[0])
        pixel = [round(_uniform(rng, ranges.pixel_u_fraction) * BEBOP2_INTRINSICS.width_px, 1),
                 round(_uniform(rng, ranges.pixel_v_fraction) * BEBOP2_INTRINSICS.height_px, 1)]
        beta = ranges.progress_beta if rng.random() < ranges.progress_probability else 0.0
        drone_entries.append({
            "name": f"camera_{i}", "start_position": _round(start), "yaw_deg": yaw,
            "gimbal_pitch_deg": pitch,
            "shot": {"rail": [_round(p) for p in rail], "beta": beta,
                     "framing": [{"subject": subject, "pixel": pixel,
                                  "distance_m": round(distance, 3)}]},
        })
    corners = np.vstack([r[:, :2] for r in rails] + [p.points for p in paths])
    lo, hi = corners.min(axis=0) - 3.0, corners.max(axis=0) + 3.0
    keep_clear = rails + [p.points for p in paths]
    obstacles = _obstacles(rng, keep_clear, lo + 1.0, hi - 1.0, ranges)
    top = max(float(r[:, 2].max()) for r in rails) + 3.0
    duration = min(max(p.walk_time_s() for p in paths) + ranges.tail_s, ranges.max_duration_s)
    return {
        "name": f"{GENERATED_PREFIX}{seed}" + (f":{drones}" if drones is not None else ""),
        "description": f"Procedural shot (seed {seed}): {n_drones} drone(s), {n_actors} actor(s), "
                       f"{len(obstacles)} obstacle(s).",
        "duration_s": round(duration, 2),
        "flight_volume": {"min_corner": _round([*lo, 0.0]), "max_corner": _round([*hi, top])},
        "obstacles": obstacles,
        "actors": [{"name": f"actor_{k}", "motion": {
            "type": "waypoints", "waypoints": [_round(q) for q in p.points],
            "speeds_m_s": _round(p.speeds), "pauses_s": _round(p.pauses),
            "start_time_s": round(p.start_s, 3)}} for k, p in enumerate(paths)],
        "drones": drone_entries,
    }


def attempt_seed(seed: int, attempt: int) -> int:
    """The document seed of the `attempt`-th draw for shot seed `seed` (attempt 0: `seed`)."""
    if attempt == 0:
        return seed
    return int(np.random.SeedSequence([seed, attempt]).generate_state(1)[0])


@functools.lru_cache(maxsize=256)
def generated_scenario(seed: int, drones: int | None = None,
                       ranges: GeneratorRanges = DEFAULT_RANGES, *, attempts: int = 25,
                       tolerance_px: float = 10.0) -> Scenario:
    """The first of the seed's documents (`attempt_seed`) that loads and that the feasibility
    check accepts at `tolerance_px`; ValueError when none of `attempts` does. Cached: a name
    resolved again (the env, the policy, the layout check) costs no second search."""
    from cinema_env.feasibility import check_feasibility
    from cinema_env.shotfile.loader import from_document

    if seed < 0:
        raise ValueError(f"generated shot seed must be >= 0, got {seed}")
    name = f"{GENERATED_PREFIX}{seed}" + (f":{drones}" if drones is not None else "")
    reasons: list[str] = []
    for attempt in range(attempts):
        document = shot_document(attempt_seed(seed, attempt), drones, ranges)
        document["name"] = name
        scenario = from_document(document, source=name)
        report = check_feasibility(scenario, tolerance_px=tolerance_px)
        if report.feasible:
            return scenario
        reasons.append(f"{len(report.conflicts)} conflict(s)")
    raise ValueError(f"{name}: no feasible shot in {attempts} draws ({', '.join(reasons)})")
