"""RL baselines: short PPO / SAC runs, RLPolicy loading and trust, the multi-agent VecEnv adapter.

The adapter is checked the way SB3's env checker checks a Gymnasium env, as far as that applies
to a VecEnv: spaces and shapes, the reset/step API, no NaN (`VecCheckNan`), seeding, and
auto-reset semantics at truncation and at termination.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecCheckNan

import cinema_env
from cinema_env.observation import ObservationLayout
from cinema_env.procedural import expand_names
from cinema_env.scene import Scenario
from cinema_env.shotfile import load
from controllers.base import HoverPolicy
from controllers.checkpoints import (
    CHECKPOINTS_DIR,
    CheckpointNotFoundError,
    UntrustedCheckpointError,
)
from controllers.evaluation import evaluate_policy_on
from controllers.rl import RLPolicy
from controllers.rl_train import TrainConfig, train
from controllers.training_reward import LogCostReward, TerminationPenalty
from controllers.vec_adapter import HELD_OUT_SEED_BASE, ParallelVecEnv, SeedStream
from scenarios.cli import main

COMMITTED = ["imitation_single", "ppo_single", "ppo_single_finetuned", "sac_single", "ppo_team"]


def short(name: str, duration_s: float) -> Scenario:
    return dataclasses.replace(load(name), duration_s=duration_s)


def adapter(scenario: str | Scenario, n: int = 1, **kwargs) -> ParallelVecEnv:
    return ParallelVecEnv([functools.partial(cinema_env.parallel_env, scenario)] * n, **kwargs)


def rollout(policy: RLPolicy, scenario: str, seed: int, steps: int) -> np.ndarray:
    env = cinema_env.parallel_env(scenario)
    policy.reset(seed)
    observations, _ = env.reset(seed=seed)
    actions = []
    for _ in range(steps):
        action = policy.act(observations)
        actions.append(np.concatenate(list(action.values())))
        observations, *_ = env.step(action)
    env.close()
    return np.array(actions)


def quick_config(algo: str, out: Path, steps: int, **kwargs) -> TrainConfig:
    return TrainConfig(
        algo=algo, out=out, steps=steps, n_envs=1, dummy=True, eval_freq=steps,
        eval_episodes=1, checkpoint_freq=steps // 2, progress_bar=False, **kwargs,
    )


# -- training and loading ----------------------------------------------------------------------


def test_ppo_short_run_loads_acts_and_is_reproducible(tmp_path: Path) -> None:
    first = train(quick_config("ppo", tmp_path / "a", 1024, seed=3))
    second = train(quick_config("ppo", tmp_path / "b", 1024, seed=3))
    assert first["num_timesteps"] == 1024
    assert first["final_eval"]["return_mean"] == second["final_eval"]["return_mean"]
    policy_a = RLPolicy(tmp_path / "a", trusted=True)
    policy_b = RLPolicy(tmp_path / "b" / "model.zip", trusted=True)
    actions = rollout(policy_a, "dolly", 5, 40)
    assert actions.shape == (40, 6) and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    np.testing.assert_array_equal(actions, rollout(policy_a, "dolly", 5, 40))
    np.testing.assert_array_equal(actions, rollout(policy_b, "dolly", 5, 40))
    with np.load(tmp_path / "a" / "evaluations.npz") as log:
        assert log["timesteps"].tolist() == [1024]


def test_sac_short_run_loads_and_acts_deterministically(tmp_path: Path) -> None:
    record = train(quick_config("sac", tmp_path / "sac", 1200, seed=1))
    assert record["final_eval"]["episodes"] == 1
    snapshot = tmp_path / "sac" / "periodic" / "rl_model_600_steps.zip"
    assert (tmp_path / "sac" / "periodic" / "rl_model_replay_buffer_1200_steps.pkl").is_file()
    for path in (tmp_path / "sac", snapshot):
        policy = RLPolicy(path, trusted=True)
        np.testing.assert_array_equal(
            rollout(policy, "dolly", 2, 30), rollout(policy, "dolly", 2, 30)
        )


def test_stochastic_policy_is_reproducible_from_its_seed(tmp_path: Path) -> None:
    train(quick_config("ppo", tmp_path / "p", 1024))
    policy = RLPolicy(tmp_path / "p", trusted=True, deterministic=False)
    sampled = rollout(policy, "dolly", 4, 20)
    np.testing.assert_array_equal(sampled, rollout(policy, "dolly", 4, 20))
    assert not np.array_equal(sampled, rollout(RLPolicy(tmp_path / "p", trusted=True),
                                               "dolly", 4, 20))


def test_resume_continues_the_timestep_counter_and_the_curve(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train(quick_config("ppo", out, 1024))
    record = train(dataclasses.replace(quick_config("ppo", out, 1024), steps=2048, resume=True))
    assert record["num_timesteps"] == 2048 and record["resumed_at"] == [1024]
    with np.load(out / "evaluations.npz") as log:
        assert log["timesteps"].tolist() == [1024, 2048]


def test_cli_trains_a_shared_policy_on_two_drones(tmp_path: Path) -> None:
    out = tmp_path / "two"
    code = main(["train", "ppo", "--scenario", "two_drone_visibility", "--steps", "2048",
                 "--n-envs", "1", "--eval-freq", "2048", "--eval-episodes", "1",
                 "--checkpoint-freq", "2048", "--termination-penalty", "10", "--no-progress",
                 "--out", str(out)])
    assert code == 0
    run = json.loads((out / "run.json").read_text())
    assert run["slots_per_env"] == 2 and run["num_timesteps"] == 2048
    assert run["termination_penalty"] == 10.0
    assert set(run["final_eval_episodes"][0]["returns"]) == {"drone_0", "drone_1"}
    actions = RLPolicy(out, trusted=True).act(
        cinema_env.parallel_env("two_drone_visibility").reset(seed=0)[0]
    )
    assert set(actions) == {"drone_0", "drone_1"}


def test_rl_policy_refuses_an_untrusted_path(tmp_path: Path) -> None:
    (tmp_path / "anything").mkdir()
    with pytest.raises(UntrustedCheckpointError, match="trusted=True"):
        RLPolicy(tmp_path / "anything")
    with pytest.raises(UntrustedCheckpointError):
        RLPolicy(CHECKPOINTS_DIR / ".." / "README.md")


def test_rl_policy_tells_a_missing_path_from_an_untrusted_one(tmp_path: Path) -> None:
    with pytest.raises(CheckpointNotFoundError, match="does not exist"):
        RLPolicy(tmp_path / "nosuch")
    with pytest.raises(CheckpointNotFoundError, match="does not exist"):
        RLPolicy(tmp_path / "nosuch", trusted=True)
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointNotFoundError, match="incomplete"):
        RLPolicy(tmp_path / "empty", trusted=True)


def test_checkpoint_paths_resolve_from_the_working_directory_then_the_repository(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from controllers.checkpoints import resolve_checkpoint

    monkeypatch.chdir(tmp_path)
    assert resolve_checkpoint("checkpoints/ppo_single") == CHECKPOINTS_DIR / "ppo_single"
    assert resolve_checkpoint("ppo_single") == CHECKPOINTS_DIR / "ppo_single"
    (tmp_path / "checkpoints" / "ppo_single").mkdir(parents=True)
    local = (tmp_path / "checkpoints" / "ppo_single").resolve()
    assert resolve_checkpoint("checkpoints/ppo_single") == local


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_checkpoints_load_and_act(name: str) -> None:
    policy = RLPolicy(CHECKPOINTS_DIR / name)
    scenario = expand_names(policy.run["scenario"])[0]
    env = cinema_env.parallel_env(scenario)
    observations, _ = env.reset(seed=HELD_OUT_SEED_BASE)
    for _ in range(5):
        actions = policy.act(observations)
        assert set(actions) == set(env.agents)
        assert all(a.shape == (6,) and np.all(np.abs(a) <= 1.0) for a in actions.values())
        observations, *_ = env.step(actions)
    env.close()
    assert (CHECKPOINTS_DIR / name / "model.zip").stat().st_size < 6_000_000


def test_evaluate_policy_on_reports_the_env_return() -> None:
    scenario = short("dolly", 1.0)
    (result,) = evaluate_policy_on(scenario, HoverPolicy(1, 1), [7])
    env = cinema_env.parallel_env(scenario)
    observations, _ = env.reset(seed=7)
    total, policy = 0.0, HoverPolicy(1, 1)
    while env.agents:
        observations, rewards, *_ = env.step(policy.act(observations))
        total += rewards["drone_0"]
    assert result.steps == 30 and not result.terminated
    assert result.team_return == pytest.approx(total)
    assert 0.0 <= result.in_frame_fraction <= 1.0


# -- the multi-agent VecEnv adapter ------------------------------------------------------------


def test_adapter_spaces_shapes_and_no_nans() -> None:
    venv = adapter("two_drone_visibility", 2)
    assert venv.num_envs == 4
    reference = cinema_env.parallel_env("two_drone_visibility")
    assert venv.observation_space == reference.observation_space("drone_0")
    checked = VecCheckNan(venv, raise_exception=True)
    observations = checked.reset()
    assert observations.shape == (4, venv.observation_space.shape[0])
    assert observations.dtype == np.float32
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = rng.uniform(-0.2, 0.2, (4, 6)).astype(np.float32)
        observations, rewards, dones, infos = checked.step(actions)
        assert observations.shape == (4, venv.observation_space.shape[0])
        assert rewards.shape == (4,) and dones.shape == (4,) and len(infos) == 4
        assert all(venv.observation_space.contains(o) for o in observations)
    assert venv.get_attr("possible_agents") == [["drone_0", "drone_1"]] * 4
    assert venv.env_is_wrapped(Monitor) == [False] * 4
    assert venv.env_method("shot", "drone_1", indices=[2])[0].beta == 0.0
    venv.set_attr("render_mode", None, indices=0)
    checked.close()


def test_adapter_seed_reproduces_and_subprocesses_match() -> None:
    def trace(venv: ParallelVecEnv) -> np.ndarray:
        venv.seed(11)
        frames = [venv.reset()]
        for _ in range(10):
            frames.append(venv.step(np.full((venv.num_envs, 6), 0.1, np.float32))[0])
        return np.array(frames)

    local = adapter("two_drone_visibility", 2)
    first = trace(local)
    np.testing.assert_array_equal(first, trace(local))
    local.close()
    remote = adapter("two_drone_visibility", 2, subprocess=True)
    np.testing.assert_array_equal(first, trace(remote))
    assert remote.seed(5) == [5, 5, 6, 6]
    remote.close()


def test_adapter_truncation_at_the_time_limit() -> None:
    scenario = short("two_drone_visibility", 0.5)
    venv = adapter(scenario)
    layout = ObservationLayout(1, 2)
    venv.reset()
    zeros = np.zeros((2, 6), np.float32)
    for _ in range(14):
        _, _, dones, infos = venv.step(zeros)
        assert not dones.any() and not any(i["TimeLimit.truncated"] for i in infos)
    observations, _, dones, infos = venv.step(zeros)
    assert dones.all()
    for observation, info in zip(observations, infos, strict=True):
        assert info["TimeLimit.truncated"] is True
        terminal = layout.split(info["terminal_observation"])
        assert terminal["time_remaining_s"][0] == pytest.approx(0.0, abs=1e-6)
        assert layout.split(observation)["time_remaining_s"][0] == pytest.approx(0.5)
    venv.close()


def test_adapter_termination_is_not_truncation() -> None:
    venv = adapter("two_drone_visibility")
    venv.reset()
    down = np.tile(np.array([-1, 0, 0, 0, 0, 0], np.float32), (2, 1))
    for _ in range(200):
        _, _, dones, infos = venv.step(down)
        if dones.any():
            break
    assert dones.all()
    assert all(i["TimeLimit.truncated"] is False and "terminal_observation" in i for i in infos)
    assert any(i["collisions"] for i in infos)
    venv.close()


def test_held_out_seeds_never_meet_training_seeds() -> None:
    training = SeedStream(0)
    assert all(0 <= training.next() < HELD_OUT_SEED_BASE for _ in range(1000))
    held_out = SeedStream(HELD_OUT_SEED_BASE, cycle=3)
    assert [held_out.next() for _ in range(7)] == [
        HELD_OUT_SEED_BASE + k % 3 for k in range(7)
    ]


def test_termination_penalty_shapes_only_crash_steps() -> None:
    down = np.tile(np.array([-1, 0, 0, 0, 0, 0], np.float32), (2, 1))
    for scenario, crashes in ((short("two_drone_visibility", 0.5), False),
                              ("two_drone_visibility", True)):
        plain, shaped = adapter(scenario), TerminationPenalty(adapter(scenario), 1000.0)
        plain.seed(2)
        shaped.seed(2)
        plain.reset()
        shaped.reset()
        for _ in range(200):
            _, reward, dones, infos = plain.step(down)
            _, shaped_reward, _, _ = shaped.step(down)
            if dones.any():
                break
        assert bool(infos[0]["collisions"]) is crashes
        np.testing.assert_allclose(shaped_reward, reward - (1000.0 if crashes else 0.0))
        plain.close()
        shaped.close()


def test_log_cost_reward_charges_steps_lost_steps_and_crashes_in_log_terms() -> None:
    """Every step -log(1 + c); the crash step also log(1 + B) per control step the take loses
    (counted here from the shot's duration) and log(1 + P) for a drone that collided."""
    weights = cinema_env.costs.DEFAULT_WEIGHTS
    bound, penalty = weights.step_cost_bound, weights.collision_penalty
    plain, logged = adapter("two_drone_visibility"), LogCostReward(adapter("two_drone_visibility"))
    down = np.tile(np.array([-1, 0, 0, 0, 0, 0], np.float32), (2, 1))
    plain.seed(2)
    logged.seed(2)
    plain.reset()
    logged.reset()
    scenario = load("two_drone_visibility")
    total_steps = round(scenario.duration_s * scenario.control_hz)
    steps = 0
    while steps < total_steps:
        steps += 1
        _, reward, dones, infos = plain.step(down)
        _, learner_reward, _, _ = logged.step(down)
        costs = np.array([min(info["step_cost"], bound) for info in infos])
        if dones.any():
            break
        np.testing.assert_allclose(learner_reward, -np.log1p(costs), rtol=1e-6)
    lost = total_steps - steps
    collided = np.array([bool(info["collisions"]) for info in infos])
    assert lost > 0 and collided.any()
    np.testing.assert_allclose(reward, -(costs + lost * bound + penalty * collided), rtol=1e-6)
    np.testing.assert_allclose(
        learner_reward,
        -(np.log1p(costs) + lost * np.log1p(bound) + np.log1p(penalty) * collided), rtol=1e-6)
    plain.close()
    logged.close()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_numpy_actor_gives_sb3s_deterministic_action(algo: str) -> None:
    """`NumpyActor` of a fresh PPO and SAC model (random weights) against SB3's own
    ``predict(deterministic=True)`` on random normalised observations, to float32 rounding."""
    from controllers.numpy_actor import NumpyActor
    from controllers.rl import ALGORITHMS
    from controllers.rl_train import hyperparameters

    env = gymnasium.make("cinema_env/SingleDrone-v0")
    model = ALGORITHMS[algo]("MlpPolicy", env, seed=3, device="cpu",
                             **hyperparameters(algo, 2000))  # type: ignore[arg-type]
    actor = NumpyActor.of(model)
    assert actor is not None
    observations = np.random.default_rng(0).normal(0.0, 2.0, (5, env.observation_space.shape[0]))
    expected, _ = model.predict(observations.astype(np.float32), deterministic=True)
    np.testing.assert_allclose(np.clip(actor(observations), -1, 1), np.clip(expected, -1, 1),
                               rtol=1e-5, atol=1e-5)
    env.close()
