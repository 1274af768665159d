"""Imitation of the MPCC: behaviour cloning, then DAgger, into a stable-baselines3 policy.

The expert is `controllers.mpcc.MPCCPolicy` flying the env's own observations. Round 0 flies
the expert alone and records (observation, expert action) for every drone and step
(behaviour cloning). Each DAgger round r >= 1 (Ross et al., AISTATS 2011) flies the mixture
that applies, independently at every step and drone, the expert's action with probability
``beta_decay ** r`` and the learner's otherwise, while the expert labels every visited
observation; the data of all rounds are aggregated and the learner is refitted on them. The
learner is the policy network of an SB3 PPO or SAC model (`controllers.rl_train.hyperparameters`'
architecture), so `cinema train --init-from` can fine-tune it with RL, and the run directory
is the same as a `controllers.rl_train.train` run's (``model.zip``, ``vecnormalize.pkl``,
``run.json``): `controllers.rl.RLPolicy` loads it. The fit minimises the mean squared error
between the learner's deterministic action (PPO: the Gaussian mean; SAC: the tanh-squashed
mean) and the expert's normalised action in [-1, 1]^6, on observations normalised by the
data's mean and standard deviation (stored as the VecNormalize statistics).

Training shots: any scenario names with one observation layout (e.g. ``generated:SEED``
shots, `cinema_env.procedural`); every episode flies a shot drawn from them with a fresh
seed from the training seed range (`controllers.vec_adapter.SeedStream`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize
from tqdm import tqdm

from cinema_env.env import CinemaParallelEnv, resolve_scenario
from cinema_env.observation import ObservationLayout
from cinema_env.procedural import compact_names
from controllers.checkpoints import MODEL_FILE, NORMALIZE_FILE, RUN_FILE
from controllers.mpcc import MPCCPolicy
from controllers.vec_adapter import SeedStream, held_out_seeds

Learner = Literal["ppo", "sac"]
MIN_OBSERVATION_STD = 0.01
"""Floor of the normalising standard deviation (observation units): a field that is constant
in the training data (a rail length, a beta) would otherwise turn any other value met later
into a clipped +-10."""


@dataclass(frozen=True)
class ImitationConfig:
    """One imitation run (``cinema imitate``).

    scenarios: training shot names (one observation layout); episodes_per_round: episodes
    flown per round (round 0 is the expert alone); rounds: DAgger rounds after it; epochs,
    batch_size, learning_rate: the fit after every round (Adam); beta_decay: the expert's
    share in round r is beta_decay ** r; eval_scenario / eval_episodes: the held-out check
    after every round (the env's true return).
    """

    out: Path
    scenarios: tuple[str, ...] = ("dolly",)
    learner: Learner = "ppo"
    rounds: int = 4
    episodes_per_round: int = 6
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    beta_decay: float = 0.5
    seed: int = 0
    eval_scenario: str | None = None
    eval_episodes: int = 3
    progress_bar: bool = True
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise ValueError("ImitationConfig.scenarios must name at least one shot")
        if self.learner not in ("ppo", "sac"):
            raise ValueError(f"ImitationConfig.learner must be 'ppo' or 'sac', got "
                             f"{self.learner!r}")
        for name in ("rounds", "episodes_per_round", "epochs", "batch_size", "eval_episodes"):
            value = getattr(self, name)
            if value < (0 if name in ("rounds", "eval_episodes") else 1):
                raise ValueError(f"ImitationConfig.{name} must be positive, got {value}")
        if not 0.0 <= self.beta_decay < 1.0:
            raise ValueError(f"ImitationConfig.beta_decay must be in [0, 1), got "
                             f"{self.beta_decay}")

    def command(self) -> str:
        """The ``cinema imitate`` command line that reproduces this run."""
        parts = ["cinema", "imitate", "--scenarios", compact_names(self.scenarios),
                 "--learner", self.learner, "--rounds", str(self.rounds),
                 "--episodes-per-round", str(self.episodes_per_round), "--epochs",
                 str(self.epochs), "--seed", str(self.seed), "--out", str(self.out)]
        if self.eval_scenario:
            parts += ["--eval-scenario", self.eval_scenario]
        parts += ["--eval-episodes", str(self.eval_episodes)]
        return " ".join(parts)


@dataclass
class Dataset:
    """Aggregated (observation, expert action) pairs of every drone and step."""

    observations: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)

    def add(self, observations: dict[str, np.ndarray], actions: dict[str, np.ndarray]) -> None:
        for agent, observation in observations.items():
            self.observations.append(np.asarray(observation, dtype=np.float32))
            self.actions.append(np.asarray(actions[agent], dtype=np.float32))

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.stack(self.observations), np.stack(self.actions)

    def __len__(self) -> int:
        return len(self.observations)


@dataclass(frozen=True)
class RoundRecord:
    """What one round flew and what the refitted learner scores on the held-out seeds."""

    round: int
    expert_share: float
    samples: int
    episodes_ended_early: int
    fit_loss: float
    """Mean squared action error of the fit on all data so far (last epoch)."""
    label_variance: float
    """Variance of the expert's actions in that data (the loss of predicting their mean)."""
    eval_return_mean: float
    eval_ended_early: int
    wall_time_s: float


def layout_of(scenario: str) -> ObservationLayout:
    """The observation layout the env gives for shot `scenario`."""
    spec = resolve_scenario(scenario)
    return ObservationLayout(len(spec.actors), len(spec.drones))


def common_layout(scenarios: Sequence[str]) -> ObservationLayout:
    """The one layout of `scenarios`; ValueError naming the first shot whose layout differs."""
    first = layout_of(scenarios[0])
    for name in scenarios[1:]:
        layout = layout_of(name)
        if layout != first:
            raise ValueError(f"training shot {name!r} has {layout.n_subjects} subject(s) and "
                             f"{layout.n_drones} drone(s), {scenarios[0]!r} has "
                             f"{first.n_subjects} and {first.n_drones}: one policy needs one "
                             "observation layout")
    return first


class _Learner:
    """The SB3 model whose policy network is fitted, with fixed observation statistics."""

    def __init__(self, config: ImitationConfig) -> None:
        from controllers.rl import ALGORITHMS
        from controllers.rl_envs import make_vec_env
        from controllers.rl_train import hyperparameters

        self.venv = VecNormalize(make_vec_env(config.scenarios[0], 1, subprocess=False),
                                 training=False, norm_reward=False)
        params = hyperparameters(config.learner, 1_000_000)
        self.model = ALGORITHMS[config.learner]("MlpPolicy", self.venv, seed=config.seed,
                                                device="cpu", verbose=0, **params)
        self.fitted = False

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(observations)
        batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in agents])
        actions, _ = self.model.predict(self.venv.normalize_obs(batch), deterministic=True)
        clipped = np.clip(actions, -1.0, 1.0).astype(np.float32)
        return {agent: clipped[i] for i, agent in enumerate(agents)}

    def fit(self, observations: np.ndarray, actions: np.ndarray, config: ImitationConfig,
            rng: np.random.Generator) -> float:
        """Refit on all the data so far, `observations` (S, size) and the expert's `actions`
        (S, 6); the last epoch's mean loss."""
        rms = self.venv.obs_rms
        assert isinstance(rms, RunningMeanStd)  # (a Box observation space: one running mean)
        rms.mean = observations.mean(axis=0).astype(np.float64)
        rms.var = np.maximum(observations.var(axis=0), MIN_OBSERVATION_STD**2).astype(np.float64)
        rms.count = float(len(observations))
        inputs = torch.as_tensor(self.venv.normalize_obs(observations), dtype=torch.float32)
        targets = torch.as_tensor(actions, dtype=torch.float32)
        policy = self.model.policy
        policy.set_training_mode(True)
        optimiser = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
        loss_value = math.nan
        for _ in range(config.epochs):
            order = torch.as_tensor(rng.permutation(len(inputs)))
            losses = []
            for start in range(0, len(order), config.batch_size):
                batch = order[start:start + config.batch_size]
                predicted = policy._predict(inputs[batch], deterministic=True)
                loss = torch.nn.functional.mse_loss(predicted, targets[batch])
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                losses.append(loss.item())
            loss_value = float(np.mean(losses))
        policy.set_training_mode(False)
        self.fitted = True
        return loss_value


def fly(env: CinemaParallelEnv, seed: int, expert: MPCCPolicy, learner: _Learner | None,
        expert_share: float, rng: np.random.Generator, data: Dataset | None) -> tuple[float, bool]:
    """One episode of the mixture (the expert alone when `learner` is None); every visited
    observation labelled by the expert into `data`. Returns (team return, ended early)."""
    expert.reset(seed)
    observations, _ = env.reset(seed=seed)
    total, ended_early = 0.0, False
    while env.agents:
        labels = expert.act(observations)
        if data is not None:
            data.add(observations, labels)
        actions = labels
        if learner is not None:
            mine = learner.act(observations)
            actions = {a: labels[a] if rng.random() < expert_share else mine[a]
                       for a in observations}
        observations, rewards, terminations, _, _ = env.step(actions)
        total += float(sum(rewards.values()))
        ended_early = ended_early or any(terminations.values())
    return total, ended_early


class _Shot:
    """One training or evaluation shot: its env and its expert, built once."""

    def __init__(self, name: str) -> None:
        scenario = resolve_scenario(name)
        self.env = CinemaParallelEnv(scenario)
        # No solve-time budget: the expert's labels must not depend on the machine's load.
        self.expert = MPCCPolicy(scenario, solve_budget_s=math.inf)


def imitate(config: ImitationConfig) -> dict[str, Any]:
    """Run behaviour cloning and `config.rounds` DAgger rounds; returns the run.json record."""
    from controllers.rl_train import code_version

    torch.set_num_threads(config.torch_threads)
    code = code_version()  # the code this run starts on (the tree may change while it runs)
    common_layout(config.scenarios)
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(config.seed)
    stream = SeedStream(config.seed)
    shots: dict[str, _Shot] = {}
    eval_name = config.eval_scenario or config.scenarios[0]
    evaluation = shots.setdefault(eval_name, _Shot(eval_name))
    learner = _Learner(config)
    data = Dataset()
    rounds: list[RoundRecord] = []
    start = time.perf_counter()
    total_episodes = (config.rounds + 1) * config.episodes_per_round
    bar = tqdm(total=total_episodes, unit="episode", disable=not config.progress_bar)
    try:
        for r in range(config.rounds + 1):
            share = config.beta_decay ** r if r else 1.0
            early = 0
            for _ in range(config.episodes_per_round):
                name = config.scenarios[int(rng.integers(len(config.scenarios)))]
                shot = shots[name] if name in shots else shots.setdefault(name, _Shot(name))
                _, ended = fly(shot.env, stream.next(), shot.expert, learner if r else None,
                               share, rng, data)
                early += ended
                bar.update(1)
            observations, actions = data.arrays()
            loss = learner.fit(observations, actions, config, rng)
            evaluations = [fly(evaluation.env, seed, evaluation.expert, learner, 0.0, rng, None)
                           for seed in held_out_seeds(config.eval_episodes)]
            rounds.append(RoundRecord(
                round=r, expert_share=share, samples=len(data), episodes_ended_early=early,
                fit_loss=loss, label_variance=float(np.mean(actions.var(axis=0))),
                eval_return_mean=float(np.mean([e[0] for e in evaluations]))
                if evaluations else math.nan,
                eval_ended_early=sum(e[1] for e in evaluations),
                wall_time_s=time.perf_counter() - start,
            ))
    finally:
        bar.close()
        for shot in shots.values():
            shot.env.close()
    learner.model.save(out / MODEL_FILE)
    learner.venv.save(str(out / NORMALIZE_FILE))
    learner.venv.close()
    layout = layout_of(config.scenarios[0])
    record = {
        "algo": config.learner, "method": "imitation (behaviour cloning + DAgger, MPCC expert)",
        "scenario": config.scenarios[0], "scenarios": list(config.scenarios),
        "seed": config.seed, "command": config.command(), "code": code,
        "observation_layout": [[name, list(shape)] for name, shape in layout.fields],
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()},
        "rounds": [asdict(r) for r in rounds], "samples": len(data),
        "wall_time_s": time.perf_counter() - start,
    }
    (out / RUN_FILE).write_text(json.dumps(record, indent=2))
    return record
