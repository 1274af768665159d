"""Procedural shots: seeded random shot documents that the feasibility check accepts.

A generated shot has 1-2 actors walking copies of one random path (a random heading; a
polyline of 1-3 legs with random speeds, a chance of a pause at every inner waypoint, and a
start delay), one behind the other, 1-4 drones on one side of the action (the 180-degree
rule of film: no camera looks at another across it), at most two per actor, and 0-3
obstacles (pillars and boxes) placed clear of every rail, where each drone flies and the
actor paths. Each drone's shot is of one kind (`cinema_env.procedural_rails.KINDS`, drawn
with `GeneratorRanges.kind_probabilities`):

- ``beside``: a rail beside its subject's path at a random lateral offset and height, with a
  target distance the rail can give and beta 0 (the subject drives progress) or 0.1 (the rail
  is travelled on its own);
- ``follow`` and ``orbit``: a subject-relative rail carried along by the subject's estimate;
- ``wall``: a beside rail with beta 0 and a yawed box wall behind it at a small clearance, the
  framing distance lying beyond the wall.

Only one-drone shots draw follow, orbit and wall: a team draws from `TEAM_KINDS` (beside),
every rail on one lateral line beside the action, a subject's second drone staggered ahead
of the first. Every drone frames its subject at a random pixel near the thirds.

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
from cinema_env.procedural_rails import (
    KINDS,
    SUBJECT_RAIL_KINDS,
    ActorPath,
    DroneRail,
    beside_rail,
    follow_rail,
    nearest_on_polyline,
    orbit_rail,
    rounded,
    uniform,
    wall_boxes,
)
from cinema_env.scene import Scenario

GENERATED_PREFIX = "generated:"
"""Scenario names of the form ``generated:SEED[:DRONES]`` are procedural shots."""
STAGGER_PER_OFFSET = 0.6
"""A shared subject's drones stand at most this many rail offsets ahead of or behind it: each
then sees the other about 59 degrees off its optical axis, outside the 40-degree half-field."""
ACTOR_HEIGHT_M = 1.8
"""The actors' height (m): the loader's default, used to aim the start gimbal."""
TEAM_KINDS = ("beside",)
"""The kinds a shot of two or more drones draws from (their probabilities renormalised). A
trailing or circling drone crosses to the other cameras' side of the action and into their
images; on a wall shot's beta-0 rails the staggered drones slide along towards the distance
beyond the wall, into each other's images (docs/scenarios.md, "Procedural shots")."""


@dataclass(frozen=True)
class GeneratorRanges:
    """What the generator draws from (closed ranges; m, s, m/s, px, degrees).

    `kind_probabilities` gives each kind's chance in a one-drone shot; a team draws its one
    kind from `TEAM_KINDS` with those probabilities renormalised. Follow and orbit shots walk
    turns of at most `subject_rail_leg_turn_deg`, a wall shot `wall_leg_turn_deg` (a wall
    bends with its rail); an orbit's actor walks at `orbit_actor_speed_m_s`, so the drone's
    speed (the walker's plus the orbit's tangential speed) stays moderate."""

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
    kind_probabilities: tuple[tuple[str, float], ...] = (
        ("beside", 0.4), ("follow", 0.2), ("orbit", 0.2), ("wall", 0.2))
    subject_rail_leg_turn_deg: float = 20.0
    follow_behind_m: tuple[float, float] = (2.5, 5.0)
    follow_beside_m: tuple[float, float] = (0.0, 2.0)
    follow_above_m: tuple[float, float] = (1.0, 2.5)
    orbit_radius_m: tuple[float, float] = (3.0, 5.0)
    orbit_height_m: tuple[float, float] = (1.0, 3.0)
    orbit_speed_m_s: tuple[float, float] = (0.3, 1.0)
    orbit_actor_speed_m_s: tuple[float, float] = (0.4, 0.9)
    wall_leg_turn_deg: float = 12.0
    wall_rail_offset_m: tuple[float, float] = (2.5, 4.0)
    wall_clearance_m: tuple[float, float] = (0.5, 0.8)
    wall_thickness_m: float = 0.2
    wall_above_rail_m: tuple[float, float] = (1.0, 2.0)
    wall_distance_beyond_m: tuple[float, float] = (1.5, 4.0)

    def __post_init__(self) -> None:
        for name in ("drones", "actors", "legs"):
            lo, hi = getattr(self, name)
            if not 1 <= lo <= hi:
                raise ValueError(f"GeneratorRanges.{name} must satisfy 1 <= low <= high, got "
                                 f"{(lo, hi)}")
        if self.drones[1] > 4:
            raise ValueError(f"GeneratorRanges.drones allows at most 4, got {self.drones}")
        names = [k for k, _ in self.kind_probabilities]
        weights = [p for _, p in self.kind_probabilities]
        if (set(names) - set(KINDS) or len(set(names)) != len(names) or min(weights) < 0
                or sum(weights) <= 0):
            raise ValueError("GeneratorRanges.kind_probabilities must give distinct kinds of "
                             f"{KINDS} non-negative weights with a positive sum, got "
                             f"{self.kind_probabilities}")

    def kind_weights(self, drones: int) -> dict[str, float]:
        """The probability of each kind in a shot of `drones` drones (sums to 1; a team's
        kinds are `TEAM_KINDS`). ValueError when no allowed kind has weight."""
        allowed = {k: p for k, p in self.kind_probabilities if drones == 1 or k in TEAM_KINDS}
        total = sum(allowed.values())
        if total <= 0:
            raise ValueError(f"GeneratorRanges.kind_probabilities gives no weight to the "
                             f"kinds of a {drones}-drone shot {TEAM_KINDS}")
        return {k: p / total for k, p in allowed.items() if p > 0}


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


def _integer(rng: np.random.Generator, bounds: tuple[int, int]) -> int:
    return int(rng.integers(bounds[0], bounds[1] + 1))


def _actor_path(rng: np.random.Generator, start: np.ndarray, heading: float, turn_deg: float,
                speed_m_s: tuple[float, float], ranges: GeneratorRanges) -> ActorPath:
    """A polyline walked from `start` roughly along `heading` (rad), each leg turned at most
    `turn_deg` from it, with speeds drawn from `speed_m_s` and pauses."""
    points = [start]
    direction = heading
    n_legs = _integer(rng, ranges.legs)
    for _ in range(n_legs):
        direction = heading + math.radians(rng.uniform(-turn_deg, turn_deg))
        length = uniform(rng, ranges.leg_length_m)
        points.append(points[-1] + length * np.array([math.cos(direction), math.sin(direction)]))
    speeds = [uniform(rng, speed_m_s) for _ in range(n_legs)]
    pauses = [0.0] + [
        uniform(rng, ranges.pause_s) if rng.random() < ranges.pause_probability else 0.0
        for _ in range(n_legs - 1)
    ] + [0.0]
    return ActorPath(np.array(points), speeds, pauses, uniform(rng, ranges.start_delay_s))


def _obstacles(rng: np.random.Generator, keep_clear: list[tuple[np.ndarray, float]],
               lo: np.ndarray, hi: np.ndarray, ranges: GeneratorRanges) -> list[dict[str, Any]]:
    """0-3 pillars and boxes inside [lo, hi] (ground, m), each at least the clearance plus the
    line's extra margin (m) from every polyline of `keep_clear`."""
    placed: list[dict[str, Any]] = []
    wanted = _integer(rng, ranges.obstacles) if ranges.obstacles[1] > 0 else 0
    for attempt in range(40 * max(wanted, 1)):
        if len(placed) >= wanted:
            break
        centre = rng.uniform(lo, hi)
        pillar = rng.random() < 0.6
        size = uniform(rng, (0.2, 0.4)) if pillar else uniform(rng, (0.3, 0.8))
        reach = size * (1.0 if pillar else math.sqrt(2.0))
        if any(nearest_on_polyline(centre, line)[1] < reach + ranges.obstacle_clearance_m + extra
               for line, extra in keep_clear):
            continue
        name = f"{'pillar' if pillar else 'box'}_{len(placed)}_{attempt}"
        height = uniform(rng, (1.5, 4.0))
        if pillar:
            placed.append({"type": "cylinder", "name": name,
                           "base_center": rounded([*centre, 0.0]), "radius_m": round(size, 3),
                           "height_m": round(height, 3)})
        else:
            placed.append({"type": "box", "name": name,
                           "center": rounded([*centre, height / 2]),
                           "half_extents": rounded([size, size, height / 2]),
                           "yaw_deg": round(float(rng.uniform(0.0, 90.0)), 2)})
        keep_clear.append((np.array([centre, centre]), 0.0))
    return placed


def _aim_deg(position: np.ndarray, subject_xy: np.ndarray) -> tuple[float, float]:
    """(yaw, gimbal pitch positive down) in degrees that look from `position` at the subject's
    centre."""
    d = np.array([subject_xy[0] - position[0], subject_xy[1] - position[1],
                  ACTOR_HEIGHT_M / 2 - position[2]])
    yaw = math.degrees(math.atan2(d[1], d[0]))
    pitch = math.degrees(math.atan2(-d[2], math.hypot(d[0], d[1])))
    return round(yaw, 2), round(float(np.clip(pitch, -15.0, 80.0)), 2)


def _draw_kind(rng: np.random.Generator, drones: int, ranges: GeneratorRanges) -> str:
    weights = ranges.kind_weights(drones)
    names = list(weights)
    return names[int(rng.choice(len(names), p=np.asarray(list(weights.values()))))]


def _world_rail(rng: np.random.Generator, kind: str, index: int, path: ActorPath,
                offset_m: float, along_m: float, along: np.ndarray, wall_clearance_m: float,
                ranges: GeneratorRanges) -> DroneRail:
    """A ``beside`` or ``wall`` drone's rail `offset_m` to the right of `path`, shifted
    `along_m` along the unit walking direction `along` (2,); a wall's face stands
    `wall_clearance_m` behind it."""
    height = uniform(rng, ranges.rail_height_m)
    rail = beside_rail(path.points, offset_m, along_m, height, ranges.rail_extension_m)
    distance = math.sqrt(offset_m**2 + along_m**2 + (height - ACTOR_HEIGHT_M / 2) ** 2)
    start = nearest_on_polyline(path.points[0] + along_m * along, rail)[0]
    walls: list[dict[str, Any]] = []
    beta = ranges.progress_beta if rng.random() < ranges.progress_probability else 0.0
    if kind == "wall":
        beta = 0.0
        walls = wall_boxes(rail, wall_clearance_m, ranges.wall_thickness_m,
                           height + uniform(rng, ranges.wall_above_rail_m), str(index))
        distance += uniform(rng, ranges.wall_distance_beyond_m)
    return DroneRail({"rail": [rounded(p) for p in rail], "beta": beta}, start, distance, rail,
                     walls=walls)


def _subject_rail(rng: np.random.Generator, kind: str, path: ActorPath, duration_s: float,
                  ranges: GeneratorRanges) -> DroneRail:
    """A ``follow`` or ``orbit`` drone's rail around subject 0 walking `path`."""
    if kind == "follow":
        return follow_rail(rng, 0, path, duration_s, ranges.follow_behind_m,
                           ranges.follow_beside_m, ranges.follow_above_m)
    return orbit_rail(rng, 0, path, duration_s, ranges.orbit_radius_m, ranges.orbit_height_m,
                      ranges.orbit_speed_m_s)


def shot_document(seed: int, drones: int | None = None,
                  ranges: GeneratorRanges = DEFAULT_RANGES) -> dict[str, Any]:
    """One random shot as shot-file data (the loader validates it); `drones` None draws the
    count from `ranges.drones`.

    Layout: every actor walks a copy of one random polyline, the k-th shifted ahead along the
    walking heading and sideways. A one-drone shot's kind is drawn from all `KINDS`; in a
    team (`TEAM_KINDS`) every rail lies on the cameras' side, at one lateral line beside its
    subject's copy, and a subject's second drone is staggered
    ahead of the first (both look at it from either side of the perpendicular, at most
    `STAGGER_PER_OFFSET` times the rail offset along, so neither sits in the other's image)."""
    rng = np.random.default_rng(seed)
    n_drones = _integer(rng, ranges.drones) if drones is None else drones
    if not 1 <= n_drones <= 4:
        raise ValueError(f"drones must be in 1..4, got {n_drones}")
    n_actors = (n_drones + 1) // 2 if n_drones > 2 else min(_integer(rng, ranges.actors), n_drones)
    kind = _draw_kind(rng, n_drones, ranges)
    heading = float(rng.uniform(-math.pi, math.pi))
    along = np.array([math.cos(heading), math.sin(heading)])
    right = np.array([along[1], -along[0]])
    turn_deg = {"beside": ranges.leg_turn_deg, "wall": ranges.wall_leg_turn_deg}.get(
        kind, ranges.subject_rail_leg_turn_deg)
    base = _actor_path(rng, np.zeros(2), heading, turn_deg,
                       ranges.orbit_actor_speed_m_s if kind == "orbit" else ranges.speed_m_s,
                       ranges)
    line_m = uniform(rng, ranges.wall_rail_offset_m if kind == "wall" else ranges.rail_offset_m)
    subjects = [i % n_actors for i in range(n_drones)]
    staggers = [uniform(rng, ranges.shared_subject_stagger_m) for _ in range(n_actors)]
    staggers = [min(a, STAGGER_PER_OFFSET * line_m) if subjects.count(k) > 1 else 0.0
                for k, a in enumerate(staggers)]
    paths: list[ActorPath] = []
    shift_m = 0.0
    for k in range(n_actors):
        if k:
            shift_m += staggers[k - 1] + staggers[k] + uniform(rng, ranges.actor_spacing_m)
        lateral = uniform(rng, (-1.0, 1.0)) if k else 0.0
        paths.append(ActorPath(base.points + shift_m * along + lateral * right, base.speeds,
                               base.pauses, base.start_s))
    duration = min(max(p.walk_time_s() for p in paths) + ranges.tail_s, ranges.max_duration_s)
    wall_clearance = uniform(rng, ranges.wall_clearance_m)
    drone_rails: list[DroneRail] = []
    seen = [0] * n_actors
    for i, subject in enumerate(subjects):
        if kind in SUBJECT_RAIL_KINDS:
            drone_rails.append(_subject_rail(rng, kind, paths[subject], duration, ranges))
            continue
        along_m = staggers[subject] * (1.0 if seen[subject] else -1.0 if staggers[subject] else 0.0)
        seen[subject] += 1
        lateral = float(np.dot(paths[subject].points[0] - paths[0].points[0], right))
        drone_rails.append(_world_rail(rng, kind, i, paths[subject], line_m - lateral, along_m,
                                       along, wall_clearance, ranges))
    drone_entries: list[dict[str, Any]] = []
    for i, (subject, drone) in enumerate(zip(subjects, drone_rails, strict=True)):
        yaw, pitch = _aim_deg(drone.start, paths[subject].points[0])
        pixel = [round(uniform(rng, ranges.pixel_u_fraction) * BEBOP2_INTRINSICS.width_px, 1),
                 round(uniform(rng, ranges.pixel_v_fraction) * BEBOP2_INTRINSICS.height_px, 1)]
        drone_entries.append({
            "name": f"camera_{i}", "start_position": rounded(drone.start), "yaw_deg": yaw,
            "gimbal_pitch_deg": pitch,
            "shot": {**drone.shot, "framing": [{"subject": subject, "pixel": pixel,
                                                "distance_m": round(drone.distance_m, 3)}]},
        })
    walls = [w for d in drone_rails for w in d.walls]
    wall_points = [np.array([w["center"][:2]]) for w in walls]
    corners = np.vstack([d.flown[:, :2] for d in drone_rails] + [p.points for p in paths]
                        + wall_points)
    lo, hi = corners.min(axis=0) - 3.0, corners.max(axis=0) + 3.0
    # a wall's far face is nearer its rail than the clearance obstacles keep from the rail
    keep_clear = ([(d.flown, 0.0) for d in drone_rails]
                  + [(p.points, max(d.path_clearance_m for d in drone_rails)) for p in paths])
    obstacles = walls + _obstacles(rng, keep_clear, lo + 1.0, hi - 1.0, ranges)
    top = max(float(d.flown[:, 2].max()) for d in drone_rails) + 3.0
    return {
        "name": f"{GENERATED_PREFIX}{seed}" + (f":{drones}" if drones is not None else ""),
        "description": f"Procedural shot (seed {seed}): {n_drones} drone(s) of kind {kind}, "
                       f"{n_actors} actor(s), {len(obstacles) - len(walls)} obstacle(s).",
        "duration_s": round(duration, 2),
        "flight_volume": {"min_corner": rounded([*lo, 0.0]), "max_corner": rounded([*hi, top])},
        "obstacles": obstacles,
        "actors": [{"name": f"actor_{k}", "motion": {
            "type": "waypoints", "waypoints": [rounded(q) for q in p.points],
            "speeds_m_s": rounded(p.speeds), "pauses_s": rounded(p.pauses),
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
