"""Learned baselines: load a stable-baselines3 run and act through the Policy protocol.

`RLPolicy` loads a run directory of `controllers.rl_train.train` (or one of its snapshots) and
acts for every agent given (parameter sharing): observations in the env's layout, normalised
with the run's saved statistics; actions in the normalised box ``[-1, 1]^6``. Training is
`controllers.rl_train`; scoring any policy is `controllers.evaluation`.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from gymnasium.spaces import flatdim
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from cinema_env.observation import ObservationLayout
from controllers.checkpoints import check_layout, checked_checkpoint
from controllers.numpy_actor import NumpyActor

Algorithm = Literal["ppo", "sac"]
ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}


class RLPolicy:
    """A trained SB3 policy acting for every agent given (parameter sharing).

    checkpoint_path: a run directory of `train` (model.zip + vecnormalize.pkl + run.json), its
    model.zip, or a ``periodic/rl_model_<N>_steps.zip`` snapshot, found and checked by
    `controllers.checkpoints.checked_checkpoint` (working directory first, then the
    repository's ``checkpoints/``; a path outside it is refused unless ``trusted=True``, since
    SB3 files carry pickles). Observations are normalised with the saved
    statistics, which are never updated. deterministic: the mean action (else sampled; then
    `reset(seed)` seeds torch's global generator). layout: the env's observation layout; a
    checkpoint trained on another raises `controllers.checkpoints.LayoutMismatchError` naming
    the field.
    """

    def __init__(
        self, checkpoint_path: str | Path, *, trusted: bool = False, deterministic: bool = True,
        layout: ObservationLayout | None = None,
    ) -> None:
        model_path, normalize_path, run_path = checked_checkpoint(checkpoint_path, trusted)
        self.run = json.loads(run_path.read_text())
        self.model = ALGORITHMS[self.run["algo"]].load(model_path, device="cpu")
        if layout is not None:
            observation_size = flatdim(self.model.observation_space)
            check_layout(self.run, str(checkpoint_path), layout.fields, observation_size)
        with normalize_path.open("rb") as f:
            self.normalizer: VecNormalize = pickle.load(f)
        self.normalizer.training = False
        self.deterministic = deterministic
        self.numpy_actor = NumpyActor.of(self.model) if deterministic else None
        """The deterministic action without torch (`controllers.numpy_actor`; None: SB3's
        ``predict``)."""

    def reset(self, seed: int | None = None) -> None:
        """Stateless (an MLP); a seed fixes the sampling of a stochastic policy."""
        if seed is not None and not self.deterministic:
            torch.manual_seed(seed)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(observations)
        batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in agents])
        normalised = self.normalizer.normalize_obs(batch)
        if self.numpy_actor is not None:
            actions = self.numpy_actor(np.asarray(normalised))
        else:
            actions, _ = self.model.predict(normalised, deterministic=self.deterministic)
        actions = np.clip(actions, -1.0, 1.0).astype(np.float32)
        return {agent: actions[i] for i, agent in enumerate(agents)}
