"""ShotMixture: one drone, a different shot per episode, chosen by the seed."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from cinema_env.procedural import expand_names
from cinema_env.shot_mixture import ShotMixture

SHOTS = expand_names("generated:0-2:1")


def test_expand_names() -> None:
    assert SHOTS == ("generated:0:1", "generated:1:1", "generated:2:1")
    assert expand_names("dolly, generated:4-5") == ("dolly", "generated:4", "generated:5")
    with pytest.raises(ValueError, match="generated:5-4"):
        expand_names("generated:5-4")


def test_the_mixture_passes_gymnasiums_checker() -> None:
    env = ShotMixture(SHOTS)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_a_seed_always_flies_the_same_shot_and_episode() -> None:
    env = ShotMixture(SHOTS, cache_size=1)
    try:
        flown = {}
        for seed in (0, 1, 2, 3, 0):
            observation, info = env.reset(seed=seed)
            assert info["scenario"] == SHOTS[env.shot_of(seed)]
            step = env.step(np.zeros(env.action_space.shape, dtype=np.float32))[0]
            flown.setdefault(seed, (info["scenario"], observation, step))
            name, first, second = flown[seed]
            assert info["scenario"] == name
            assert np.array_equal(observation, first) and np.array_equal(step, second)
        assert {flown[s][0] for s in (0, 1, 2)} == set(SHOTS)
        assert len(env._cache._envs) == 1  # the least recently used envs were closed
    finally:
        env.close()


def test_shots_of_another_layout_are_refused_by_name() -> None:
    env = ShotMixture(["dolly", "house"])
    try:
        with pytest.raises(ValueError, match="'house'.*one layout"):
            for seed in range(4):
                env.reset(seed=seed)
    finally:
        env.close()


def test_rl_trains_on_a_mixture_and_evaluates_on_held_out_shots(tmp_path) -> None:  # noqa: ANN001
    pytest.importorskip("stable_baselines3")
    from controllers.rl_train import TrainConfig, train

    record = train(TrainConfig(
        algo="ppo", out=tmp_path / "run", scenario="generated:0-1:1",
        eval_scenario="generated:7-8:1", steps=64, n_envs=1, dummy=True, eval_freq=10**6,
        eval_episodes=1, checkpoint_freq=10**6, progress_bar=False,
        overrides=(("batch_size", 32), ("n_steps", 64)),
    ))
    assert record["final_eval"]["episodes"] == 2  # one held-out seed on each held-out shot
    assert record["observation_layout"][4] == ["subjects", [1, 6]]
    assert "--eval-scenario generated:7-8:1" in record["command"]


def test_learner_infos_keep_only_what_training_reads() -> None:
    from controllers.vec_adapter import TRAINING_INFO_KEYS, LeanInfos

    env = LeanInfos(ShotMixture(SHOTS[:1]))
    try:
        _, info = env.reset(seed=0)
        _, reward, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        assert set(info) == {*TRAINING_INFO_KEYS, "step_cost"}
        assert info["TimeLimit.truncated"] is False
        assert reward == pytest.approx(-info["step_cost"])  # no crash: minus the step cost
    finally:
        env.close()


TEAM_SHOTS = ("generated:1:2", "generated:6:2")
"""Two generated two-drone shots with one subject each (one observation layout)."""


def test_the_team_mixture_passes_pettingzoos_parallel_api_test() -> None:
    from pettingzoo.test import parallel_api_test

    from cinema_env.shot_mixture import TeamShotMixture

    env = TeamShotMixture(TEAM_SHOTS)
    try:
        parallel_api_test(env, num_cycles=20)
    finally:
        env.close()


def test_a_team_seed_always_flies_the_same_shot_and_another_layout_is_refused() -> None:
    from cinema_env.shot_mixture import TeamShotMixture

    env = TeamShotMixture(TEAM_SHOTS)
    try:
        seen = {}
        for seed in (0, 1, 0):
            observations, infos = env.reset(seed=seed)
            name = infos["drone_0"]["scenario"]
            assert name == TEAM_SHOTS[env.shot_of(seed)]
            assert seen.setdefault(seed, (name, observations["drone_1"].tobytes())) == (
                name, observations["drone_1"].tobytes())
        assert {seen[0][0], seen[1][0]} == set(TEAM_SHOTS)
    finally:
        env.close()
    mixed = TeamShotMixture(("generated:1:2", "generated:0:2"))  # one subject, then two
    try:
        with pytest.raises(ValueError, match="'generated:0:2'.*one layout"):
            for seed in range(4):
                mixed.reset(seed=seed)
    finally:
        mixed.close()


def test_a_shared_team_policy_trains_on_a_mixture(tmp_path) -> None:  # noqa: ANN001
    pytest.importorskip("stable_baselines3")
    from controllers.rl_train import TrainConfig, train

    record = train(TrainConfig(
        algo="ppo", out=tmp_path / "team", scenario=",".join(TEAM_SHOTS),
        eval_scenario="two_drone_visibility", steps=128, n_envs=1, dummy=True, eval_freq=10**6,
        eval_episodes=1, checkpoint_freq=10**6, progress_bar=False,
        overrides=(("batch_size", 32), ("n_steps", 64)),
    ))
    assert record["slots_per_env"] == 2 and record["num_timesteps"] == 128
    versions = record["code"]["versions"]
    assert versions["stable-baselines3"] and versions["torch"] and versions["python"]
    assert record["final_eval"]["episodes"] == 1
