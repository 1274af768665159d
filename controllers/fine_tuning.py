"""Fine-tuning a trained policy with RL (``cinema train --init-from RUN_DIR``).

`start_from` loads another run's policy network and observation statistics into a fresh model
(e.g. a `cinema imitate` run's behaviour-cloned PPO network); `ActorWarmup` keeps that policy
fixed while the value network, which starts untrained, learns the policy's returns, so that the
first policy updates follow a useful advantage estimate instead of the critic's noise.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from controllers.checkpoints import check_layout, checked_checkpoint
from controllers.rl import ALGORITHMS, Algorithm


def start_from(model: BaseAlgorithm, venv: VecNormalize, source: Path, algo: Algorithm,
               layout: tuple[tuple[str, tuple[int, ...]], ...]) -> dict[str, Any]:
    """Load run directory `source`'s policy parameters and observation statistics into `model`
    and `venv` (ValueError naming the mismatch: another algorithm, observation `layout` or
    network); returns the source's run.json record."""
    files = checked_checkpoint(source, trusted=True)
    run = json.loads(files[2].read_text())
    if run.get("algo") != algo:
        raise ValueError(f"--init-from {source}: a {run.get('algo')} run, not {algo}")
    check_layout(run, str(source), layout, int(np.prod(model.observation_space.shape or (0,))))
    trained = ALGORITHMS[algo].load(files[0], device="cpu")
    try:
        model.policy.load_state_dict(trained.policy.state_dict())
    except RuntimeError as error:
        raise ValueError(f"--init-from {source}: its network differs from this run's "
                         f"({error})") from None
    statistics = VecNormalize.load(str(files[1]), venv.venv)
    venv.obs_rms = statistics.obs_rms
    return run


def set_action_log_std(model: BaseAlgorithm, log_std: float) -> None:
    """Set a PPO policy's state-independent action log-std (every action dimension) to
    `log_std` (std e^log_std in the normalised action's units)."""
    with torch.no_grad():
        model.policy.log_std.fill_(log_std)  # type: ignore[operator]


def actor_parameters(model: BaseAlgorithm) -> list[torch.nn.Parameter]:
    """A PPO policy's actor: its policy MLP, action head and action log-std (not the value
    network or the features extractor, which the MLP policy's actor and critic share)."""
    policy: Any = model.policy
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(),
            policy.log_std]


class ActorWarmup(BaseCallback):
    """For the first `steps` timesteps only the value network learns: the actor's parameters
    get no gradient (PPO's optimiser skips them), then they train as usual."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps
        self.frozen = False

    def _on_training_start(self) -> None:
        self._freeze(self.model.num_timesteps < self.steps)

    def _on_rollout_start(self) -> None:
        if self.frozen and self.model.num_timesteps >= self.steps:
            self._freeze(False)

    def _on_step(self) -> bool:
        return True

    def _freeze(self, frozen: bool) -> None:
        for parameter in actor_parameters(self.model):
            parameter.requires_grad_(not frozen)
        self.frozen = frozen
