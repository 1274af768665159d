"""The env's infos: the `truth` entry holds what the reward was computed from, and θ* is in
one place after reset and after a step."""

from __future__ import annotations

import numpy as np
import pytest

from cinema_env.costs import OTHER_ROWS, other_row, stage_cost_terms, targets_array
from cinema_env.env import CinemaParallelEnv
from cinema_env.metrics import framed_values


@pytest.mark.parametrize("name", ["house", "four_drones"])
def test_the_reward_is_recomputed_from_the_truth_entry(name: str) -> None:
    env = CinemaParallelEnv(name)
    env.reset(seed=2)
    rng = np.random.default_rng(5)
    for _ in range(4):
        # Beyond the box on some axes: the truth holds the clipped action.
        actions = {a: rng.uniform(-1.5, 1.5, 6).astype(np.float32) for a in env.agents}
        _, rewards, _, _, infos = env.step(actions)
    for i, agent in enumerate(env.possible_agents):
        truth = {key: np.asarray(value) if isinstance(value, list | tuple) else value
                 for key, value in infos[agent]["truth"].items()}
        np.testing.assert_array_equal(truth["action"], np.clip(actions[agent], -1.0, 1.0))
        np.testing.assert_array_equal(truth["subjects_m"], env.world.actor_targets)
        shot = env.shot(agent)
        theta = infos[agent]["progress_m"]
        np.testing.assert_allclose(truth["rail_point_m"], shot.rail.point(theta), atol=1e-9)
        np.testing.assert_allclose(truth["rail_tangent"], shot.rail.tangent(theta), atol=1e-9)
        np.testing.assert_array_equal(
            truth["targets"], targets_array(shot.framing, len(env.scenario.actors))
        )
        assert truth["weights"] == shot.weights and truth["beta"] == shot.beta
        others = np.array([np.array(other_row(np.asarray(infos[a]["true_state"]))).ravel()
                           for a in env.possible_agents if a != agent])
        terms = stage_cost_terms(
            infos[agent]["true_state"], truth["action"], truth["theta_dot_m_s"],
            truth["subjects_m"].T, truth["targets"], truth["rail_point_m"],
            truth["rail_tangent"], others.T.reshape(OTHER_ROWS, -1), truth["weights"].vector(),
            truth["beta"], env.intrinsics, env.params,
        )
        total = float(np.asarray(terms[-1]).squeeze())
        assert rewards[agent] == pytest.approx(-total, rel=1e-9, abs=1e-9), (i, agent)
        assert infos[agent]["costs"]["total"] == pytest.approx(total, rel=1e-9, abs=1e-9)
    env.close()


def test_progress_is_in_the_same_place_after_reset_and_after_a_step() -> None:
    env = CinemaParallelEnv("dolly")
    _, infos = env.reset(seed=0)
    first = infos["drone_0"]["progress_m"]
    rail = env.shot("drone_0").rail
    assert first == pytest.approx(rail.closest_theta(env.scenario.drones[0].start_position))
    _, _, _, _, infos = env.step({"drone_0": np.zeros(6, np.float32)})
    assert "progress_m" not in infos["drone_0"]["metrics"]
    after = infos["drone_0"]["progress_m"]
    position = infos["drone_0"]["true_state"][:3]
    assert after == pytest.approx(rail.closest_theta(position), abs=1e-6)
    # The rate of θ* over the control step, as the reward takes it.
    assert infos["drone_0"]["truth"]["theta_dot_m_s"] == pytest.approx(
        (after - first) * env.scenario.control_hz, rel=1e-9, abs=1e-12
    )
    env.close()


def test_framed_values_gives_nan_only_where_a_shot_does_not_frame() -> None:
    metrics = {"framed": np.array([True, False, True]),
               "framing_error_px": np.array([3.0, 0.0, 0.0])}
    values = framed_values(metrics, "framing_error_px")
    assert values[0] == 3.0 and np.isnan(values[1]) and values[2] == 0.0
