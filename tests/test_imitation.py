"""Imitation of the MPCC: behaviour cloning and DAgger on the real env and the real expert."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from cinema_env.env import CinemaParallelEnv  # noqa: E402
from cinema_env.shotfile import load  # noqa: E402
from controllers.imitation import (  # noqa: E402
    Dataset,
    ImitationConfig,
    common_layout,
    fly,
    imitate,
)
from controllers.mpcc import MPCCPolicy  # noqa: E402
from controllers.rl import RLPolicy  # noqa: E402

LIBRARY = Path(__file__).resolve().parents[1] / "cinema_env" / "shotfile" / "library"


@pytest.fixture(scope="module")
def short_dolly(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The library dolly cut to 2 s (60 control steps)."""
    text = (LIBRARY / "dolly.yaml").read_text().replace("duration_s: 18.0", "duration_s: 2.0")
    assert "duration_s: 2.0" in text
    path = tmp_path_factory.mktemp("shots") / "short_dolly.yaml"
    path.write_text(text)
    return path


def test_config_errors_name_the_field(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="ImitationConfig.scenarios"):
        ImitationConfig(out=tmp_path, scenarios=())
    with pytest.raises(ValueError, match="ImitationConfig.beta_decay"):
        ImitationConfig(out=tmp_path, beta_decay=1.0)
    with pytest.raises(ValueError, match="ImitationConfig.learner"):
        ImitationConfig(out=tmp_path, learner="dqn")  # type: ignore[arg-type]


def test_shots_with_different_layouts_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="'house'.*one observation layout"):
        common_layout(["dolly", "house"])


def test_the_expert_labels_every_drone_and_step(short_dolly: Path) -> None:
    scenario = load(short_dolly)
    env = CinemaParallelEnv(scenario)
    try:
        data = Dataset()
        total, ended = fly(env, 3, MPCCPolicy(scenario), None, 1.0, np.random.default_rng(0),
                           data)
    finally:
        env.close()
    observations, actions = data.arrays()
    assert len(data) == round(2.0 * scenario.control_hz) * len(scenario.drones)
    assert observations.shape[1] == env.observation_space("drone_0").shape[0]
    assert np.all(np.abs(actions) <= 1.0) and not ended and np.isfinite(total)


def test_cloning_and_dagger_fit_the_expert_and_save_a_loadable_run(
    short_dolly: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    record = imitate(ImitationConfig(
        out=out, scenarios=(str(short_dolly),), rounds=2, episodes_per_round=2, epochs=40,
        eval_episodes=1, progress_bar=False,
    ))
    rounds = record["rounds"]
    steps = 60
    assert [r["samples"] for r in rounds] == [2 * steps, 4 * steps, 6 * steps]
    assert [r["expert_share"] for r in rounds] == [1.0, 0.5, 0.25]
    assert record["observation_layout"][0] == ["position", [3]]
    # The fit explains most of the expert's action variance, and the saved run loads and acts.
    assert rounds[-1]["fit_loss"] < 0.6 * rounds[-1]["label_variance"], rounds[-1]
    policy = RLPolicy(out, trusted=True)
    observation = np.zeros(policy.normalizer.obs_rms.mean.shape, dtype=np.float32)
    action = policy.act({"drone_0": observation})["drone_0"]
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    assert all(r["eval_ended_early"] == 0 for r in rounds)


def test_a_checkpoint_on_another_layout_is_refused_by_field(
    short_dolly: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    imitate(ImitationConfig(out=out, scenarios=(str(short_dolly),), rounds=0,
                            episodes_per_round=1, epochs=1, eval_episodes=0, progress_bar=False))
    from cinema_env.observation import ObservationLayout
    from controllers.checkpoints import LayoutMismatchError

    RLPolicy(out, trusted=True, layout=ObservationLayout(1, 1))
    with pytest.raises(LayoutMismatchError, match="'subjects' of shape \\(1, 6\\).*\\(2, 6\\)"):
        RLPolicy(out, trusted=True, layout=ObservationLayout(2, 1))
    with pytest.raises(LayoutMismatchError, match="observation fields|'others'"):
        RLPolicy(out, trusted=True, layout=ObservationLayout(1, 2))


def test_training_fine_tunes_from_an_imitation_run(short_dolly: Path, tmp_path: Path) -> None:
    """`train(init_from=...)` starts PPO from the imitation run's network and observation
    statistics: with a zero learning rate the trained network is the imitation's, parameter
    for parameter; a SAC run or a two-subject shot is refused by name."""
    import torch

    from controllers.rl_train import TrainConfig, train

    source = tmp_path / "imitation"
    imitate(ImitationConfig(out=source, scenarios=(str(short_dolly),), rounds=0,
                            episodes_per_round=1, epochs=2, eval_episodes=0, progress_bar=False))
    out = tmp_path / "tuned"
    record = train(TrainConfig(
        algo="ppo", out=out, scenario=str(short_dolly), steps=64, n_envs=1, eval_freq=64,
        eval_episodes=1, checkpoint_freq=64, progress_bar=False, init_from=source,
        overrides=(("learning_rate", 0.0), ("n_steps", 64), ("batch_size", 64)),
    ))
    assert record["init_from"]["run"] == str(source)
    start, tuned = RLPolicy(source, trusted=True), RLPolicy(out, trusted=True)
    for name, value in start.model.policy.state_dict().items():
        torch.testing.assert_close(tuned.model.policy.state_dict()[name], value, rtol=0, atol=0)
    with pytest.raises(ValueError, match="a ppo run, not sac"):
        train(TrainConfig(algo="sac", out=tmp_path / "sac", scenario=str(short_dolly), steps=64,
                          n_envs=1, progress_bar=False, init_from=source))


def test_critic_warmup_trains_only_the_value_network_and_log_std_is_set(
    short_dolly: Path, tmp_path: Path
) -> None:
    """With `critic_warmup` covering the whole (short) run, a fine-tuned PPO's actor (policy
    MLP, action head) is the imitation's, parameter for parameter, while its value network
    moved; `log_std_init` replaces the source's action log-std."""
    import torch

    from controllers.rl_train import TrainConfig, train

    source = tmp_path / "imitation"
    imitate(ImitationConfig(out=source, scenarios=(str(short_dolly),), rounds=0,
                            episodes_per_round=1, epochs=2, eval_episodes=0, progress_bar=False))
    out = tmp_path / "tuned"
    train(TrainConfig(
        algo="ppo", out=out, scenario=str(short_dolly), steps=128, n_envs=1, eval_freq=128,
        eval_episodes=1, checkpoint_freq=128, progress_bar=False, init_from=source,
        critic_warmup=128,
        overrides=(("batch_size", 64), ("log_std_init", -2.5), ("n_steps", 64)),
    ))
    start = RLPolicy(source, trusted=True).model.policy.state_dict()
    tuned = RLPolicy(out, trusted=True).model.policy.state_dict()
    actor = [n for n in start if n.startswith(("mlp_extractor.policy_net", "action_net"))]
    critic = [n for n in start if n.startswith(("mlp_extractor.value_net", "value_net"))]
    assert actor and critic
    for name in actor:
        torch.testing.assert_close(tuned[name], start[name], rtol=0, atol=0)
    assert any(not torch.equal(tuned[name], start[name]) for name in critic)
    torch.testing.assert_close(tuned["log_std"], torch.full_like(start["log_std"], -2.5))
    with pytest.raises(ValueError, match="critic_warmup.*init_from"):
        TrainConfig(algo="ppo", out=tmp_path / "x", critic_warmup=64)
