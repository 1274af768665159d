"""Procedural shots: seeded, valid, of every kind in the documented shares, clear of
obstacles, feasible, and usable by name."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from cinema_env.env import CinemaParallelEnv
from cinema_env.feasibility import check_feasibility
from cinema_env.procedural import (
    DEFAULT_RANGES,
    TEAM_KINDS,
    GeneratorRanges,
    generated_scenario,
    parse_generated_name,
    shot_document,
)
from cinema_env.procedural_rails import KINDS, WALL_PREFIX, drone_kinds
from cinema_env.rails import VirtualRail
from cinema_env.scene import Box, Cylinder, FollowPath, OrbitPath, primitive_obstacles
from cinema_env.shotfile.loader import ScenarioError, from_document, load


def test_a_seed_gives_the_same_shot_and_seeds_differ() -> None:
    assert shot_document(7) == shot_document(7)
    assert shot_document(7) != shot_document(8)


def _first_seed_of_kind(kind: str, drones: int = 1) -> int:
    return next(s for s in range(200) if drone_kinds(shot_document(s, drones))[0] == kind)


@pytest.mark.parametrize("seed", range(24))
def test_documents_load_and_respect_their_ranges(seed: int) -> None:
    document = shot_document(seed)
    scenario = from_document(document, source=f"seed {seed}")
    lo, hi = DEFAULT_RANGES.drones
    assert lo <= len(scenario.drones) <= hi
    assert 1 <= len(scenario.actors) <= 2
    per_subject = [sum(t.subject == k for d in scenario.drones for t in d.shot.framing)
                   for k in range(len(scenario.actors))]
    assert max(per_subject) <= 2 and min(per_subject) >= 1
    kinds = drone_kinds(document)
    assert len(set(kinds)) == 1 and (len(kinds) == 1 or kinds[0] in TEAM_KINDS)
    for drone in scenario.drones:
        assert scenario.flight_volume.contains(np.asarray(drone.start_position))
        rail = VirtualRail(np.asarray(drone.shot.rail_points))
        assert rail.closest_theta(np.asarray(drone.start_position)) >= 0.0
        if drone.shot.subject_rail is None:
            assert DEFAULT_RANGES.rail_height_m[0] <= drone.start_position[2]
            assert drone.start_position[2] <= DEFAULT_RANGES.rail_height_m[1]


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_appears_and_its_drawn_values_lie_in_their_ranges(kind: str) -> None:
    """Each kind occurs among seeds 0-199 of one-drone shots; its framing distance is the one
    its rail gives (hand-computed from the drawn offsets), and beyond the wall for a wall."""
    r = DEFAULT_RANGES
    seeds = [s for s in range(200) if drone_kinds(shot_document(s, 1))[0] == kind]
    assert seeds
    for seed in seeds[:10]:
        scenario = from_document(shot_document(seed, 1))
        (drone,), actor = scenario.drones, scenario.actors[0]
        distance = drone.shot.framing[0].distance_m
        subject = np.array([*actor.motion.waypoints[0][:2], 0.9])  # type: ignore[union-attr]
        start = np.asarray(drone.start_position)
        relative = drone.shot.subject_rail
        if kind == "follow":
            assert relative is not None and isinstance(relative.path, FollowPath)
            path = relative.path
            assert r.follow_behind_m[0] <= path.behind_m <= r.follow_behind_m[1]
            assert r.follow_beside_m[0] <= abs(path.beside_m) <= r.follow_beside_m[1]
            assert r.follow_above_m[0] <= path.above_m <= r.follow_above_m[1]
            assert distance == pytest.approx(
                math.sqrt(path.behind_m**2 + path.beside_m**2 + path.above_m**2), abs=2e-3)
        elif kind == "orbit":
            assert relative is not None and isinstance(relative.path, OrbitPath)
            path = relative.path
            assert r.orbit_radius_m[0] <= path.radius_m <= r.orbit_radius_m[1]
            assert r.orbit_height_m[0] <= path.height_m <= r.orbit_height_m[1]
            tangential = path.radius_m * path.angular_speed_rad_s
            assert r.orbit_speed_m_s[0] - 1e-3 <= tangential <= r.orbit_speed_m_s[1] + 1e-3
            assert distance == pytest.approx(math.hypot(path.radius_m, path.height_m), abs=2e-3)
        else:
            assert relative is None
            walls = [o for o in primitive_obstacles(scenario.obstacles)
                     if o.name.startswith(WALL_PREFIX)]
            assert bool(walls) == (kind == "wall")
            if kind == "wall":
                assert drone.shot.beta == 0.0
                beyond = distance - float(np.linalg.norm(start - subject))
                assert r.wall_distance_beyond_m[0] - 0.5 <= beyond
                assert beyond <= r.wall_distance_beyond_m[1] + 0.5
        assert np.linalg.norm(start - subject) == pytest.approx(distance, rel=0.05) or (
            kind == "wall")


@pytest.mark.parametrize("seed", [s for s in range(200)
                                  if drone_kinds(shot_document(s, 1))[0] == "wall"][:6])
def test_a_wall_stands_behind_its_rail_at_the_drawn_clearance(seed: int) -> None:
    """Every point of the smoothed rail is 0.5-0.8 m (the clearance range, less a little
    where a bend's boxes meet) from the wall, and the wall lies on the far side of the rail
    from the subject's path: the subject's start is further from it than the rail."""
    scenario = from_document(shot_document(seed, 1))
    drone = scenario.drones[0]
    walls = [o for o in primitive_obstacles(scenario.obstacles) if o.name.startswith(WALL_PREFIX)]
    rail = VirtualRail(np.asarray(drone.shot.rail_points))
    samples = [rail.point(t)[:2] for t in np.linspace(0.0, rail.length, 200)]
    nearest = [min(_footprint_distance(w, xy) for w in walls) for xy in samples]
    lo, hi = DEFAULT_RANGES.wall_clearance_m
    assert min(nearest) >= lo - 0.1
    assert np.median(nearest) <= hi + 1e-3
    subject_xy = np.asarray(scenario.actors[0].motion.waypoints[0][:2])  # type: ignore[union-attr]
    start_xy = np.asarray(drone.start_position[:2])
    assert (min(_footprint_distance(w, subject_xy) for w in walls)
            > min(_footprint_distance(w, start_xy) for w in walls) + 2.0)
    assert all(w.center[2] * 2 > drone.start_position[2] + 0.9 for w in walls)


def test_the_documented_kind_probabilities_hold_over_200_seeds() -> None:
    """One-drone shots: each kind's share of 300 seeds within 0.08 of its probability (about
    3.5 binomial standard deviations); two-drone shots: team kinds only, renormalised."""
    singles = Counter(drone_kinds(shot_document(s, 1))[0] for s in range(300))
    for kind, probability in DEFAULT_RANGES.kind_probabilities:
        assert abs(singles[kind] / 300 - probability) < 0.08, (kind, singles)
    teams = Counter(drone_kinds(shot_document(s, 2))[0] for s in range(300))
    weights = dict(DEFAULT_RANGES.kind_probabilities)
    total = sum(weights[k] for k in TEAM_KINDS)
    assert set(teams) <= set(TEAM_KINDS)
    for kind in TEAM_KINDS:
        assert abs(teams[kind] / 300 - weights[kind] / total) < 0.09, (kind, teams)


def test_kind_probabilities_can_be_changed_and_bad_ones_are_refused() -> None:
    only_orbits = GeneratorRanges(kind_probabilities=(("orbit", 1.0),))
    assert {drone_kinds(shot_document(s, 1, only_orbits))[0] for s in range(5)} == {"orbit"}
    with pytest.raises(ValueError, match="no weight"):
        shot_document(0, 2, only_orbits)
    for bad in ((("spiral", 1.0),), (("orbit", -1.0), ("follow", 2.0)), (("orbit", 0.0),)):
        with pytest.raises(ValueError, match="GeneratorRanges.kind_probabilities"):
            GeneratorRanges(kind_probabilities=bad)


@pytest.mark.parametrize("drones", [1, 2, 3, 4])
def test_the_drone_count_can_be_asked_for(drones: int) -> None:
    assert len(from_document(shot_document(3, drones)).drones) == drones


@pytest.mark.parametrize("seed", range(24))
def test_obstacles_stand_clear_of_rails_and_actor_paths(seed: int) -> None:
    """Pillars and boxes (not a wall drone's own wall) keep the clearance from every world
    rail, subject rail as placed at the start and actor path, and an orbit's whole radius
    plus the clearance from its subject's path."""
    scenario = from_document(shot_document(seed))
    margin = DEFAULT_RANGES.obstacle_clearance_m - 1e-6
    lines = [np.asarray(d.shot.rail_points) for d in scenario.drones]
    lines += [np.asarray(a.motion.waypoints) for a in scenario.actors]  # type: ignore[union-attr]
    orbits = [d.shot.subject_rail.path.radius_m for d in scenario.drones
              if d.shot.subject_rail is not None and isinstance(d.shot.subject_rail.path,
                                                                OrbitPath)]
    path = np.asarray(scenario.actors[0].motion.waypoints)  # type: ignore[union-attr]
    for obstacle in primitive_obstacles(scenario.obstacles):
        if obstacle.name.startswith(WALL_PREFIX):
            continue
        for line in lines:
            for a, b in zip(line[:-1], line[1:], strict=True):
                for t in np.linspace(0.0, 1.0, 40):
                    xy = (a + t * (b - a))[:2]
                    assert _footprint_distance(obstacle, xy) >= margin, (obstacle.name, xy)
        for radius in orbits:
            for a, b in zip(path[:-1], path[1:], strict=True):
                for t in np.linspace(0.0, 1.0, 40):
                    xy = (a + t * (b - a))[:2]
                    assert _footprint_distance(obstacle, xy) >= margin + radius


def _footprint_distance(obstacle: Box | Cylinder, xy: np.ndarray) -> float:
    """Ground distance (m) from `xy` to the obstacle's footprint, computed independently."""
    if isinstance(obstacle, Cylinder):
        centre = np.asarray(obstacle.base_center[:2])
        return float(np.linalg.norm(xy - centre) - obstacle.radius_m)
    c, s = np.cos(obstacle.yaw_rad), np.sin(obstacle.yaw_rad)
    d = xy - np.asarray(obstacle.center[:2])
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    return float(np.linalg.norm(np.maximum(np.abs(local) - obstacle.half_extents[:2], 0.0)))


def test_bad_ranges_and_counts_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="GeneratorRanges.drones"):
        GeneratorRanges(drones=(0, 2))
    with pytest.raises(ValueError, match="drones must be in 1..4"):
        shot_document(1, drones=5)


def test_generated_names_parse_and_bad_ones_are_refused() -> None:
    assert parse_generated_name("generated:12") == (12, None)
    assert parse_generated_name("generated:12:3") == (12, 3)
    assert parse_generated_name("dolly") is None
    for bad in ("generated:", "generated:x", "generated:1:9", "generated:1:2:3", "generated:-1"):
        with pytest.raises(ScenarioError, match="generated"):
            load(bad)


@pytest.mark.parametrize(("seed", "drones"), [(1, 1), (4, 2)])
def test_generated_scenarios_pass_the_feasibility_check(seed: int, drones: int) -> None:
    scenario = generated_scenario(seed, drones)
    assert scenario.name == f"generated:{seed}:{drones}"
    assert len(scenario.drones) == drones
    assert check_feasibility(scenario).feasible


@pytest.mark.parametrize(("kind", "drones"), [(k, 1) for k in KINDS] + [("beside", 2)])
def test_a_first_draw_of_every_kind_passes_the_feasibility_check(kind: str, drones: int
                                                                 ) -> None:
    document = shot_document(_first_seed_of_kind(kind, drones), drones)
    assert check_feasibility(from_document(document)).feasible


def test_a_generated_shot_runs_in_the_env_by_name() -> None:
    env = CinemaParallelEnv("generated:2:2")
    try:
        observations, _ = env.reset(seed=0)
        assert len(observations) == 2
        for _ in range(5):
            actions = {agent: np.zeros(env.action_space(agent).shape) for agent in env.agents}
            observations, rewards, terminations, truncations, _ = env.step(actions)
        assert all(np.all(np.isfinite(o)) for o in observations.values())
        assert not any(terminations.values())
    finally:
        env.close()


def test_compact_names_inverts_expand_names() -> None:
    """Runs of consecutive seeds with the same drone count become ranges; other names stay."""
    from cinema_env.procedural import compact_names, expand_names

    spec = "dolly,generated:0-127:1,generated:200:1,generated:3-4:2,generated:5:1,house"
    assert compact_names(expand_names(spec)) == spec
    assert expand_names(compact_names(expand_names(spec))) == expand_names(spec)
