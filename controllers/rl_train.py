"""Train stable-baselines3 PPO or SAC on the env's own reward (the ``cinema train`` command).

Observation (and return-scale) normalisation by `VecNormalize`, TensorBoard logs, periodic
checkpoints, an evaluation callback on held-out seeds and resumable runs. A one-drone scenario
trains on the registered Gymnasium env `cinema_env/SingleDrone-v0`; a multi-drone scenario
trains one shared policy for every drone through `controllers.vec_adapter.ParallelVecEnv`
(each drone a slot; timesteps count drone-steps). By default no reward shaping is applied:
VecNormalize's reward scaling only divides the reward by a running return std for the
learner's benefit. Two documented options change what the learner's update sees, both off by
default (`controllers.training_reward`): ``--training-reward log`` (minus log(1 + step cost),
early ends and crashes in the same terms) and ``--termination-penalty P``. Every number
reported (evaluation callback, `controllers.evaluation.evaluate_policy_on`, the Monitor's
episode returns) is the env's true reward. Fine-tuning from another run (``--init-from``,
``--critic-warmup``): `controllers.fine_tuning`.

A run directory (``--out``) holds::

    model.zip, vecnormalize.pkl   the final model and its observation statistics
    run.json                      configuration, exact command, wall time, final evaluation
    evaluations.npz               the evaluation callback's log (the learning curve)
    periodic/                     CheckpointCallback snapshots (+ replay buffer for SAC)
    tb/                           TensorBoard logs

`controllers.rl.RLPolicy` loads such a directory.
"""

from __future__ import annotations

import importlib.metadata
import json
import platform
import shlex
import subprocess as sp
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
)
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from tqdm import tqdm

from cinema_env.env import resolve_scenario
from cinema_env.observation import ObservationLayout
from cinema_env.procedural import expand_names
from controllers.checkpoints import (
    CHECKPOINTS_DIR,
    MODEL_FILE,
    NORMALIZE_FILE,
    PERIODIC_DIR,
    RUN_FILE,
    SNAPSHOT_PREFIX,
    latest_snapshot,
    snapshot_files,
)
from controllers.evaluation import evaluate_on_shots, summarize
from controllers.fine_tuning import ActorWarmup, set_action_log_std, start_from
from controllers.rl import ALGORITHMS, Algorithm, RLPolicy
from controllers.rl_envs import make_vec_env
from controllers.training_reward import TRAINING_REWARDS, TrainingReward, shaped
from controllers.vec_adapter import (
    held_out_seeds,
)


def hyperparameters(algo: Algorithm, steps: int) -> dict[str, Any]:
    """The SB3 constructor arguments of each algorithm (CPU-sized networks, < 2 MB zips).

    PPO: SB3's defaults except 256x256 networks (a 64x64 `cinema imitate` run on 64
    generated shots flew dolly erratically from round to round; a fine-tuned run keeps the
    imitation's network), 1024-step rollouts per slot, minibatches of 256 and an initial
    action std of e^-1 (0.37 of the action range: std 1 crashes most early episodes). SAC: 256x256
    networks, a replay buffer holding the whole run (at most 300k transitions).
    """
    if algo == "ppo":
        return {
            "n_steps": 1024, "batch_size": 256, "n_epochs": 10, "learning_rate": 3e-4,
            "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
            "policy_kwargs": {"net_arch": [256, 256], "log_std_init": -1.0},
        }
    return {
        "learning_rate": 3e-4, "buffer_size": min(300_000, steps), "learning_starts": 1000,
        "batch_size": 256, "tau": 0.005, "gamma": 0.99, "train_freq": 1, "gradient_steps": 1,
        "policy_kwargs": {"net_arch": [256, 256]},
    }


TUNABLE_POLICY = frozenset({"log_std_init"})
"""`policy_kwargs` entries a run may override like a hyperparameter (``--set log_std_init=-2``;
for a fine-tuned run it replaces the source network's action log-std)."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run (the options of ``cinema train``).

    steps: total timesteps (drone-steps: a two-drone env step counts 2). n_envs: env copies
    (each multi-drone copy gives one slot per drone); they run in subprocesses unless `dummy`
    or n_envs == 1. eval_freq / checkpoint_freq: in timesteps. eval_episodes: held-out seeds
    per evaluation (`held_out_seeds`).
    """

    algo: Algorithm
    out: Path
    scenario: str = "dolly"
    steps: int = 100_000
    seed: int = 0
    n_envs: int = 2
    dummy: bool = False
    resume: bool = False
    eval_freq: int = 10_000
    eval_episodes: int = 5
    checkpoint_freq: int = 25_000
    progress_bar: bool = True
    torch_threads: int = 1
    termination_penalty: float = 0.0
    """Shaping (training reward only, 0 = off): `controllers.training_reward.TerminationPenalty`."""
    training_reward: TrainingReward = "env"
    """What the learner's update sees: the env's reward, or "log":
    `controllers.training_reward.LogCostReward` (reported returns are the env's either way)."""
    eval_scenario: str | None = None
    """The held-out evaluation's shot(s) (default: `scenario`), e.g. held-out generator seeds."""
    overrides: tuple[tuple[str, float], ...] = ()
    """(name, value) pairs replacing `hyperparameters` entries (a hyperparameter search)."""
    critic_warmup: int = 0
    """Fine-tuning (PPO with `init_from`): the first this many timesteps update only the value
    network (`ActorWarmup`), so that the policy starts moving against a useful critic."""
    init_from: Path | None = None
    """A run directory (such as `cinema imitate`'s) whose policy network and observation
    statistics the new model starts from (fine-tuning); its algorithm and layout must match."""

    def __post_init__(self) -> None:
        if self.training_reward not in TRAINING_REWARDS:
            raise ValueError(f"training_reward must be one of {TRAINING_REWARDS}, got "
                             f"{self.training_reward!r}")
        if self.critic_warmup and (self.algo != "ppo" or self.init_from is None):
            raise ValueError("critic_warmup trains a fine-tuned PPO's value network first: "
                             "it needs algo ppo and init_from")
        params = hyperparameters(self.algo, self.steps)
        known = (set(params) - {"policy_kwargs"}) | (set(params["policy_kwargs"]) & TUNABLE_POLICY)
        for name, _ in self.overrides:
            if name not in known:
                raise ValueError(f"unknown {self.algo} hyperparameter {name!r}; known: "
                                 f"{', '.join(sorted(known))}")

    @property
    def evaluated(self) -> str:
        """The shot(s) the held-out evaluations fly."""
        return self.eval_scenario or self.scenario

    def parameters(self) -> dict[str, Any]:
        """The SB3 constructor arguments of this run: `hyperparameters` with the overrides
        (integer-valued ones as int)."""
        params = hyperparameters(self.algo, self.steps)
        for name, value in self.overrides:
            target = params["policy_kwargs"] if name in TUNABLE_POLICY else params
            target[name] = type(target[name])(value)
        return params

    def command(self) -> str:
        """The ``cinema train`` command line that reproduces this run."""
        parts = [
            "cinema", "train", self.algo, "--scenario", self.scenario, "--steps", str(self.steps),
            "--seed", str(self.seed), "--n-envs", str(self.n_envs),
            "--eval-freq", str(self.eval_freq), "--eval-episodes", str(self.eval_episodes),
            "--checkpoint-freq", str(self.checkpoint_freq), "--out", str(self.out),
        ]
        if self.dummy:
            parts.append("--dummy")
        if self.termination_penalty:
            parts += ["--termination-penalty", str(self.termination_penalty)]
        if self.training_reward != "env":
            parts += ["--training-reward", self.training_reward]
        if self.eval_scenario:
            parts += ["--eval-scenario", self.eval_scenario]
        for name, value in self.overrides:
            parts += ["--set", f"{name}={value}"]
        if self.init_from is not None:
            parts += ["--init-from", str(self.init_from)]
        if self.critic_warmup:
            parts += ["--critic-warmup", str(self.critic_warmup)]
        return shlex.join(parts)



def code_version() -> dict[str, Any]:
    """The git commit of this checkout and its uncommitted changes under the code directories
    (the env is developed concurrently: a run is reproducible only on the same code)."""
    root = CHECKPOINTS_DIR.parent

    def git(*args: str) -> str:
        return sp.run(["git", *args], cwd=root, capture_output=True, text=True).stdout.strip()

    try:
        dirty = git("status", "--porcelain", "--", "cinema_env", "controllers", "scenarios")
        return {"commit": git("rev-parse", "HEAD"), "dirty": dirty.splitlines(),
                "versions": package_versions()}
    except OSError:
        return {"commit": None, "dirty": [], "versions": package_versions()}


RECORDED_PACKAGES = ("numpy", "torch", "stable-baselines3", "gymnasium", "pettingzoo",
                     "casadi", "pybullet")
"""The packages whose versions a run records beside its commit."""


def package_versions() -> dict[str, str | None]:
    """Python's and each `RECORDED_PACKAGES` version installed here (None: not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in RECORDED_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


# -- training ----------------------------------------------------------------------------------


class ProgressBar(BaseCallback):
    """A plain tqdm progress bar in timesteps (SB3's own bar needs `rich`)."""

    def __init__(self) -> None:
        super().__init__()
        self._bar: Any = None

    def _on_training_start(self) -> None:
        total = self.locals["total_timesteps"] - self.model.num_timesteps
        self._bar = tqdm(total=total, unit="step", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


def _shaped(venv: VecEnv, config: TrainConfig) -> VecEnv:
    """`venv` under the configured training reward (`controllers.training_reward.shaped`)."""
    return shaped(venv, config.training_reward, config.termination_penalty)


def _save_snapshot(model: BaseAlgorithm, out: Path) -> None:
    """The final state as a snapshot too (so --resume can extend a finished run)."""
    zip_path = out / PERIODIC_DIR / f"{SNAPSHOT_PREFIX}_{model.num_timesteps}_steps.zip"
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(zip_path)
    normalize_path, buffer_path = snapshot_files(zip_path)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        venv.save(str(normalize_path))
    if isinstance(model, OffPolicyAlgorithm):
        model.save_replay_buffer(buffer_path)


class TimedEvalCallback(EvalCallback):
    """SB3's EvalCallback that also logs, at each evaluation, the wall time since training
    started and the evaluation's own duration (s), for curves against wall time and for the
    training throughput without evaluation time."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.wall_times_s: list[float] = []
        self.eval_durations_s: list[float] = []
        self._start = time.perf_counter()

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        before, started = len(self.evaluations_timesteps), time.perf_counter()
        keep_going = super()._on_step()
        if len(self.evaluations_timesteps) > before:
            self.eval_durations_s.append(time.perf_counter() - started)
            self.wall_times_s.append(time.perf_counter() - self._start)
        return keep_going


def _layout(scenario: str) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """The observation fields (name, shape) the env gives for `scenario` (its first shot)."""
    spec = resolve_scenario(expand_names(scenario)[0])
    return ObservationLayout(len(spec.actors), len(spec.drones)).fields


def _eval_callback(
    config: TrainConfig, training_slots: int, evaluation_env: VecEnv
) -> TimedEvalCallback:
    """Every `config.eval_freq` timesteps, one episode per held-out seed (for every slot)."""
    callback = TimedEvalCallback(
        evaluation_env, n_eval_episodes=config.eval_episodes * evaluation_env.num_envs,
        eval_freq=max(1, config.eval_freq // training_slots), log_path=str(config.out),
        deterministic=True, verbose=0,
    )
    if config.resume and (config.out / "evaluations.npz").exists():
        with np.load(config.out / "evaluations.npz") as log:
            callback.evaluations_timesteps = log["timesteps"].tolist()
            callback.evaluations_results = log["results"].tolist()
            callback.evaluations_length = log["ep_lengths"].tolist()
    return callback


def train(config: TrainConfig) -> dict[str, Any]:
    """Train (or, with `config.resume`, continue) a run; returns the record saved as run.json.

    The final model is evaluated with `evaluate_policy_on` on the held-out seeds (the env's
    true reward) and that summary is recorded under "final_eval".
    """
    torch.set_num_threads(config.torch_threads)
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    subprocess = config.n_envs > 1 and not config.dummy
    training_env = _shaped(
        make_vec_env(config.scenario, config.n_envs, subprocess=subprocess), config
    )
    slots = training_env.num_envs // config.n_envs
    evaluation_env = VecNormalize(
        _shaped(
            make_vec_env(config.evaluated, 1, subprocess=False, held_out=config.eval_episodes),
            config,
        ),
        training=False, norm_reward=False,
    )
    snapshot = latest_snapshot(out) if config.resume else None
    previous = json.loads((out / RUN_FILE).read_text()) if snapshot else {}
    algorithm = ALGORITHMS[config.algo]
    params = config.parameters()
    origin = previous.get("init_from")  # where the network started: a resumed run keeps it
    if snapshot is None:
        if config.resume:
            print(f"--resume: no snapshot in {out / PERIODIC_DIR}; starting afresh")
        venv = VecNormalize(training_env, gamma=params["gamma"])
        model = algorithm(
            "MlpPolicy", venv, seed=config.seed, device="cpu",
            tensorboard_log=str(out / "tb"), verbose=0, **params,
        )
        if config.init_from is not None:
            source = start_from(model, venv, config.init_from, config.algo,
                                _layout(config.scenario))
            if "log_std_init" in dict(config.overrides):
                set_action_log_std(model, params["policy_kwargs"]["log_std_init"])
            origin = {"run": str(config.init_from), "code": source.get("code")}
    else:
        done_steps, zip_path = snapshot
        normalize_path, buffer_path = snapshot_files(zip_path)
        venv = VecNormalize.load(str(normalize_path), training_env)
        model = algorithm.load(zip_path, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        if isinstance(model, OffPolicyAlgorithm) and buffer_path.exists():
            model.load_replay_buffer(buffer_path)
        model.set_random_seed(config.seed + done_steps)
        print(f"resuming {zip_path.name} at {done_steps} timesteps")
    record: dict[str, Any] = {
        "algo": config.algo, "scenario": config.scenario, "steps": config.steps,
        "seed": config.seed, "n_envs": config.n_envs, "slots_per_env": slots,
        "vec_env": "subprocess" if subprocess else "dummy", "command": config.command(),
        "eval_seeds": held_out_seeds(config.eval_episodes), "hyperparameters": params,
        "observation_layout": [[name, list(shape)] for name, shape in _layout(config.scenario)],
        "termination_penalty": config.termination_penalty,
        "training_reward": config.training_reward, "code": code_version(),
        "init_from": origin,
        "wall_time_s": previous.get("wall_time_s", 0.0), "resumed_at": previous.get(
            "resumed_at", []) + ([model.num_timesteps] if snapshot else []),
    }
    (out / RUN_FILE).write_text(json.dumps(record, indent=2))
    callbacks: list[BaseCallback] = [
        CheckpointCallback(
            save_freq=max(1, config.checkpoint_freq // training_env.num_envs),
            save_path=str(out / PERIODIC_DIR), name_prefix=SNAPSHOT_PREFIX,
            save_replay_buffer=True, save_vecnormalize=True,
        ),
    ]
    evaluations = _eval_callback(config, training_env.num_envs, evaluation_env)
    callbacks.append(evaluations)
    if config.critic_warmup:
        callbacks.append(ActorWarmup(config.critic_warmup))
    if config.progress_bar:
        callbacks.append(ProgressBar())
    start = time.perf_counter()
    try:
        model.learn(
            total_timesteps=max(0, config.steps - model.num_timesteps),
            callback=CallbackList(callbacks), tb_log_name=config.algo,
            reset_num_timesteps=snapshot is None,
        )
    finally:
        learn_s = time.perf_counter() - start
        record["wall_time_s"] += learn_s
        record["num_timesteps"] = model.num_timesteps
        done = model.num_timesteps - (snapshot[0] if snapshot else 0)
        evaluating_s = sum(evaluations.eval_durations_s)
        record["throughput"] = {
            "timesteps": done, "learn_wall_time_s": learn_s, "evaluation_wall_time_s": evaluating_s,
            "steps_per_s": done / max(learn_s - evaluating_s, 1e-9),
        }
        record["curve_wall_time_s"] = previous.get("curve_wall_time_s", []) + [
            previous.get("wall_time_s", 0.0) + t for t in evaluations.wall_times_s]
        model.save(out / MODEL_FILE)
        venv.save(str(out / NORMALIZE_FILE))
        _save_snapshot(model, out)
        (out / RUN_FILE).write_text(json.dumps(record, indent=2))
        venv.close()
        evaluation_env.close()
    results = evaluate_on_shots(
        config.evaluated, RLPolicy(out, trusted=True), config.eval_episodes
    )
    record["final_eval"] = summarize(results)
    record["final_eval_episodes"] = [asdict(r) for r in results]
    (out / RUN_FILE).write_text(json.dumps(record, indent=2))
    return record
