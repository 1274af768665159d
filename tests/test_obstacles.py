"""Static obstacles and occlusion: signed distance, sight test, occlusion cost, slots, errors.

Expected values come from the scene primitives' own `contains` tests on dense samples
(brute force), hand-computed cases and finite differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest

import cinema_env
from cinema_env.costs import DEFAULT_WEIGHTS, targets_array
from cinema_env.obstacles import (
    FAR_OBSTACLE,
    UnmodelledObstacleError,
    obstacle_row,
    obstacle_rows,
    planner_primitives,
    signed_distance,
    signed_distances,
)
from cinema_env.occlusion import (
    OCCLUSION_MARGIN_M,
    TeamOcclusion,
    occlusion_cost,
    occlusion_residuals,
    sight_blocked,
    sight_fractions,
)
from cinema_env.scene import Box, Cylinder, House
from cinema_env.shotfile import load
from controllers.mpcc_obstacles import OCCLUSION_SPREAD_M_S, ObstacleSlots

PRIMITIVES = (
    Box((1.0, -2.0, 1.0), (1.2, 0.3, 1.0), yaw_rad=0.7, name="yawed_box"),
    Cylinder((-1.5, 1.0, 0.0), 0.4, 3.0, name="pillar"),
)


def _solid_samples(obstacle: Box | Cylinder, step: float) -> np.ndarray:
    """World points filling the primitive (a grid over its bounding box kept by `contains`)."""
    if isinstance(obstacle, Box):
        reach = float(np.linalg.norm(obstacle.half_extents))
        center = np.asarray(obstacle.center)
    else:
        reach = obstacle.radius_m + obstacle.height_m
        center = np.asarray(obstacle.base_center) + [0, 0, obstacle.height_m / 2]
    axis = np.arange(-reach, reach + step, step)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3) + center
    return np.array([p for p in grid if obstacle.contains(p)])


@pytest.mark.parametrize("obstacle", PRIMITIVES, ids=lambda o: o.name)
def test_signed_distance_outside_is_the_distance_to_the_solid(
    obstacle: Box | Cylinder, rng: np.random.Generator
) -> None:
    step = 0.05
    solid = _solid_samples(obstacle, step)
    row = obstacle_row(obstacle)
    points = rng.uniform(-4, 4, (30, 3)) + [0, 0, 1.5]
    points = np.array([p for p in points if not obstacle.contains(p)])
    brute = np.array([np.min(np.linalg.norm(solid - p, axis=1)) for p in points])
    values = signed_distances(points, row[None, :])[:, 0]
    # the grid's samples lie up to half a diagonal step inside the true surface
    assert np.all(values <= brute + 1e-9)
    assert np.all(values >= brute - step * math.sqrt(3))


@pytest.mark.parametrize("obstacle", PRIMITIVES, ids=lambda o: o.name)
def test_signed_distance_inside_is_minus_the_depth_to_the_nearest_face(
    obstacle: Box | Cylinder, rng: np.random.Generator
) -> None:
    row = obstacle_row(obstacle)
    solid = _solid_samples(obstacle, 0.1)
    for point in solid[rng.choice(len(solid), 20, replace=False)]:
        # the largest margin by which the solid can shrink and still contain the point
        low, high = 0.0, 5.0
        for _ in range(40):
            mid = (low + high) / 2
            low, high = (mid, high) if obstacle.contains(point, -mid) else (low, mid)
        assert signed_distance(point, row) == pytest.approx(-low, abs=1e-6)


def test_a_house_is_its_walls_and_an_unknown_obstacle_is_named() -> None:
    house = House((0.0, 0.0), (6.0, 5.0))
    assert len(obstacle_rows((house,))) == len(house.to_boxes())

    @dataclass(frozen=True)
    class Sphere:
        name: str = "ball"

    with pytest.raises(UnmodelledObstacleError, match="'ball' \\(Sphere\\)"):
        planner_primitives((house, Sphere()))


def test_the_env_and_the_planner_refuse_an_unmodelled_obstacle() -> None:
    from controllers.mpcc import MPCCPolicy

    @dataclass(frozen=True)
    class Net:
        name: str = "safety_net"

    scenario = load("dolly_pillar")
    scenario = type(scenario)(**{**scenario.__dict__, "obstacles": (Net(),)})
    with pytest.raises(UnmodelledObstacleError, match="safety_net"):
        MPCCPolicy(scenario)
    with pytest.raises(UnmodelledObstacleError, match="safety_net"):
        cinema_env.parallel_env(scenario)


def test_a_shot_with_an_obstacle_the_planner_cannot_model_does_not_load(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A kind of obstacle the file format knows but the planner has no signed distance for
    (here the schema's cylinder made to build a net) is reported when the shot loads, by its
    index and name, before any env or policy exists."""
    from cinema_env.shotfile import ScenarioError
    from cinema_env.shotfile.schema import CylinderModel

    @dataclass(frozen=True)
    class Net:
        name: str

    monkeypatch.setattr(CylinderModel, "to_scene", lambda model: Net(model.name))
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]: .*'rail_pillar' \(Net\)"):
        load("dolly_pillar")
    monkeypatch.undo()
    assert load("dolly_pillar").obstacles


def test_sight_blocked_agrees_with_dense_sampling(rng: np.random.Generator) -> None:
    rows = obstacle_rows(PRIMITIVES)
    for _ in range(200):
        camera, subject = rng.uniform(-4, 4, 3) + [0, 0, 1.5], rng.uniform(-4, 4, 3) + [0, 0, 1]
        samples = camera + np.linspace(0, 1, 4001)[:, None] * (subject - camera)
        dense = any(o.contains(p) for o in PRIMITIVES for p in samples)
        if not dense and any(
            o.contains(p, 0.01) for o in PRIMITIVES for p in samples
        ):
            continue  # grazing within 1 cm: sampling cannot decide
        assert sight_blocked(camera, subject, rows) == dense


def test_occlusion_cost_hand_computed_cases() -> None:
    pillar = obstacle_rows((Cylinder((0.0, 0.0, 0.0), 0.3, 4.0),)).T
    q_o = 40.0
    subject = np.array([[0.0], [4.0], [0.9]])
    through = occlusion_cost(np.array([0.0, -4.0, 2.0]), subject, np.array([1.0]), pillar, q_o)
    assert through == pytest.approx(q_o * (OCCLUSION_MARGIN_M + 0.3) ** 2, rel=1e-5)
    grazing = occlusion_cost(np.array([0.4, -4.0, 2.0]), subject + [[0.4], [0], [0]],
                             np.array([1.0]), pillar, q_o)
    assert grazing == pytest.approx(q_o * (OCCLUSION_MARGIN_M - 0.1) ** 2, abs=1e-4)
    clear = occlusion_cost(np.array([2.0, -4.0, 2.0]), subject + [[2], [0], [0]],
                           np.array([1.0]), pillar, q_o)
    unframed = occlusion_cost(np.array([0.0, -4.0, 2.0]), subject, np.array([0.0]), pillar, q_o)
    over = occlusion_cost(np.array([0.0, -4.0, 6.0]), np.array([[0.0], [4.0], [5.0]]),
                          np.array([1.0]), pillar, q_o)
    assert clear == 0.0 and unframed == 0.0 and over == 0.0


def test_a_planning_spread_widens_the_margin_by_its_share_at_the_sight_point() -> None:
    """A sight line 1.0 m beside a 0.3 m pillar's axis, the pillar a quarter of the way from
    the camera: d = 0.7 m at fraction 0.25, clear of the 0.2 m margin without a spread; a
    spread of 2.4 m adds 0.25 * 2.4 = 0.6 m there, so depth 0.2 + 0.6 - 0.7 = 0.1 m."""
    pillar = obstacle_rows((Cylinder((1.0, -2.0, 0.0), 0.3, 4.0),)).T
    camera, subject = np.array([0.0, -4.0, 2.0]), np.array([[0.0], [4.0], [2.0]])
    fractions = np.asarray(sight_fractions(camera, subject, pillar))
    assert fractions[0, 0] == pytest.approx(0.25)
    q_o, weight = 10.0, np.array([0.5])
    plain = occlusion_residuals(camera, subject, weight, pillar, fractions, q_o)
    assert float(plain) == 0.0
    spread = occlusion_residuals(camera, subject, weight, pillar, fractions, q_o, 2.4)
    assert float(spread) == pytest.approx(math.sqrt(q_o * 0.5) * 0.1, rel=1e-6)
    assert occlusion_cost(camera, subject, weight, pillar, q_o) == 0.0


def test_occlusion_cost_gradient_matches_finite_differences() -> None:
    rows = obstacle_rows(PRIMITIVES).T
    subjects = np.array([[1.2, -3.5, 0.9], [-1.0, 3.0, 0.9]]).T
    weights = np.array([1.0, 0.5])
    camera = ca.SX.sym("camera", 3)
    cost = occlusion_cost(camera, subjects, weights, rows, 40.0)
    gradient = ca.Function("g", [camera], [ca.gradient(cost, camera)])
    point = np.array([0.9, -0.2, 1.8])
    assert float(occlusion_cost(point, subjects, weights, rows, 40.0)) > 0
    h = 1e-6
    numeric = [
        (occlusion_cost(point + h * e, subjects, weights, rows, 40.0)
         - occlusion_cost(point - h * e, subjects, weights, rows, 40.0)) / (2 * h)
        for e in np.eye(3)
    ]
    np.testing.assert_allclose(np.asarray(gradient(point)).ravel(), numeric, rtol=1e-4, atol=1e-6)


def test_team_occlusion_flags_and_costs_each_drone() -> None:
    team = TeamOcclusion(obstacle_rows((Cylinder((0.0, 0.0, 0.0), 0.3, 4.0),)))
    cameras = np.array([[0.0, -4.0, 2.0], [3.0, -4.0, 2.0]])
    subjects = np.array([[0.0, 4.0, 0.9]])
    costs, occluded = team.evaluate(cameras, subjects, np.ones((2, 1)), np.array([40.0, 40.0]))
    assert occluded.tolist() == [[True], [False]]
    assert costs[0] == pytest.approx(10.0, rel=1e-5) and costs[1] == 0.0


def test_slots_hold_the_nearest_obstacles_within_reach() -> None:
    pillars = tuple(Cylinder((float(x), 0.0, 0.0), 0.3, 4.0, name=f"p{x}") for x in (0, 3, 9))
    slots = ObstacleSlots(pillars, cinema_env.model.DEFAULT_PARAMS, 2.0, n_obstacles=2,
                          n_occluders=1, reach_m=5.0)
    rows = slots.keep_out(np.array([[2.0, 0.0, 2.0], [2.5, 1.0, 2.0]]))
    assert rows[:, 0].tolist() == [3.0, 0.0]
    far = slots.keep_out(np.array([[20.0, 0.0, 2.0]]))
    np.testing.assert_array_equal(far, np.tile(FAR_OBSTACLE, (2, 1)))
    occluders = slots.occluders(
        np.array([[9.0, -4.0, 2.0]]), np.array([[[9.0, 4.0, 0.9]]]), np.array([1.0])
    )
    assert occluders[0, 0] == 9.0
    np.testing.assert_allclose(slots.spreads(np.array([0.0, 0.5, 2.0])),
                               OCCLUSION_SPREAD_M_S * np.array([0.0, 0.5, 2.0]))
    with pytest.raises(ValueError, match="spread_m_s"):
        ObstacleSlots(pillars, cinema_env.model.DEFAULT_PARAMS, 2.0, spread_m_s=-1.0)


def test_env_reward_carries_the_occlusion_cost_and_the_metric() -> None:
    env = cinema_env.parallel_env("pillar_gallery")
    env.reset(seed=0)
    action = {a: np.zeros(6, np.float32) for a in env.agents}
    _, rewards, _, _, infos = env.step(action)
    rows = obstacle_rows(env.scenario.obstacles)
    subjects = np.array([infos[a]["true_state"][:3] for a in env.agents])
    for agent, info in infos.items():
        costs = info["costs"]
        framed = targets_array(
            env.scenario.drones[int(agent.split("_")[1])].shot.framing, len(env.scenario.actors)
        )[3]
        expected = occlusion_cost(
            info["true_state"][:3], env.world.actor_targets.T.copy(), framed, rows.T,
            DEFAULT_WEIGHTS.occlusion_per_m2,
        )
        assert costs["occlusion"] == pytest.approx(expected)
        assert rewards[agent] == pytest.approx(-costs["total"])
        assert len(info["metrics"]["subject_occluded"]) == len(env.scenario.actors)
    assert subjects.shape == (2, 3)
    env.close()


def test_collision_events_compare_field_by_field() -> None:
    from cinema_env.sim.contacts import CollisionEvent

    event = CollisionEvent(0, "drone", "drone_1", 0.5, np.array([1.0, 2.0, 3.0]))
    assert event == CollisionEvent(0, "drone", "drone_1", 0.5, np.array([1.0, 2.0, 3.0]))
    assert event != CollisionEvent(0, "drone", "drone_1", 0.5, np.array([1.0, 2.0, 3.5]))
    assert len({event, CollisionEvent(0, "drone", "drone_1", 0.5, np.array([1.0, 2.0, 3.0]))}) == 1
