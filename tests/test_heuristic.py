"""Baselines on the paper's model as the plant: heuristic look-at/follow-rail, hover, random."""

from __future__ import annotations

import numpy as np

from cinema_env.observation import agent_index
from controllers.base import HoverPolicy, RandomPolicy
from controllers.heuristic import HeuristicPolicy
from tests.test_mpcc import ModelLoop, walking_subject_loop


def test_heuristic_keeps_a_walking_subject_in_frame_and_follows_the_rail() -> None:
    loop = walking_subject_loop()
    policy = HeuristicPolicy(loop.scenario)
    framing, contour = [], []
    for step in range(150):
        loop.step(policy.act(loop.observations()))
        if step >= 60:
            framing.append(loop.framing_error_px(0, 0))
            contour.append(loop.contour_error_m(0))
    assert max(framing) < 120.0, "the subject stays well inside the 856 x 480 image"
    assert max(contour) < 0.5
    assert loop.x[0][0] > 2.0, "beta > 0: the drone advances along the rail"


def test_hover_brakes_a_moving_drone_to_rest_at_constant_height() -> None:
    loop: ModelLoop = walking_subject_loop()
    loop.x[0][3:5] = [1.5, -1.0]
    height = loop.x[0][2]
    policy = HoverPolicy(loop.n_subjects, loop.n_drones)
    for _ in range(150):
        loop.step(policy.act(loop.observations()))
    assert np.linalg.norm(loop.x[0][3:5]) < 0.05
    assert abs(np.degrees(loop.x[0][5])) < 1.0 and abs(np.degrees(loop.x[0][6])) < 1.0
    assert loop.x[0][2] == height


def test_random_policy_is_reproducible_from_its_seed() -> None:
    observations = {"drone_0": np.zeros(3), "drone_1": np.zeros(3)}
    first = RandomPolicy(seed=7)
    a = [first.act(observations) for _ in range(3)]
    first.reset()
    b = [first.act(observations) for _ in range(3)]
    for x, y in zip(a, b, strict=True):
        for agent in observations:
            assert x[agent].dtype == np.float32 and x[agent].shape == (6,)
            assert np.all(np.abs(x[agent]) <= 1.0)
            np.testing.assert_array_equal(x[agent], y[agent])


def test_agent_names_map_to_drone_indices() -> None:
    assert agent_index("drone_12") == 12
