"""Procedural shots: seeded, valid, clear of obstacles, feasible, and usable by name."""

from __future__ import annotations

import numpy as np
import pytest

from cinema_env.env import CinemaParallelEnv
from cinema_env.feasibility import check_feasibility
from cinema_env.procedural import (
    DEFAULT_RANGES,
    GeneratorRanges,
    generated_scenario,
    parse_generated_name,
    shot_document,
)
from cinema_env.rails import VirtualRail
from cinema_env.scene import Box, Cylinder, primitive_obstacles
from cinema_env.shotfile.loader import ScenarioError, from_document, load


def test_a_seed_gives_the_same_shot_and_seeds_differ() -> None:
    assert shot_document(7) == shot_document(7)
    assert shot_document(7) != shot_document(8)


@pytest.mark.parametrize("seed", range(12))
def test_documents_load_and_respect_their_ranges(seed: int) -> None:
    scenario = from_document(shot_document(seed), source=f"seed {seed}")
    lo, hi = DEFAULT_RANGES.drones
    assert lo <= len(scenario.drones) <= hi
    assert 1 <= len(scenario.actors) <= 2
    per_subject = [sum(t.subject == k for d in scenario.drones for t in d.shot.framing)
                   for k in range(len(scenario.actors))]
    assert max(per_subject) <= 2 and min(per_subject) >= 1
    for drone in scenario.drones:
        assert scenario.flight_volume.contains(np.asarray(drone.start_position))
        rail = VirtualRail(np.asarray(drone.shot.rail_points))
        assert rail.closest_theta(np.asarray(drone.start_position)) >= 0.0
        assert DEFAULT_RANGES.rail_height_m[0] <= drone.start_position[2]
        assert drone.start_position[2] <= DEFAULT_RANGES.rail_height_m[1]


@pytest.mark.parametrize("drones", [1, 2, 3, 4])
def test_the_drone_count_can_be_asked_for(drones: int) -> None:
    assert len(from_document(shot_document(3, drones)).drones) == drones


@pytest.mark.parametrize("seed", range(12))
def test_obstacles_stand_clear_of_rails_and_actor_paths(seed: int) -> None:
    scenario = from_document(shot_document(seed))
    margin = DEFAULT_RANGES.obstacle_clearance_m - 1e-6
    lines = [np.asarray(d.shot.rail_points) for d in scenario.drones]
    lines += [np.asarray(a.motion.waypoints) for a in scenario.actors]  # type: ignore[union-attr]
    for obstacle in primitive_obstacles(scenario.obstacles):
        for line in lines:
            for a, b in zip(line[:-1], line[1:], strict=True):
                for t in np.linspace(0.0, 1.0, 40):
                    xy = (a + t * (b - a))[:2]
                    assert _footprint_distance(obstacle, xy) >= margin, (obstacle.name, xy)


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
