"""Train a PPO or SAC baseline (stable-baselines3) on a shot and save it to a run directory.

``cinema train {ppo,sac} [--scenario NAME] [--steps N] [--seed S] [--n-envs N] [--resume]
--out PATH``. A one-drone shot trains on `cinema_env/SingleDrone-v0`; a multi-drone shot trains
one shared policy for every drone (timesteps count drone-steps). See `controllers.rl_train` for the
run directory's contents and docs/rl.md for the committed runs.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from scenarios.cli_options import (
    CommandError,
    add_progress,
    int_at_least,
    progress_enabled,
    require,
)


def _penalty(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema train``."""
    positive = int_at_least(1)
    parser.add_argument("algo", choices=["ppo", "sac"], help="the learning algorithm")
    parser.add_argument("--scenario", default="dolly", help="library shot name or YAML path")
    parser.add_argument("--steps", type=positive, default=100_000, help="total timesteps")
    parser.add_argument("--seed", type=int, default=0, help="seed of networks and episodes")
    parser.add_argument("--n-envs", type=positive, default=2, help="env copies (subprocesses)")
    parser.add_argument("--dummy", action="store_true", help="DummyVecEnv (no subprocesses)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the latest snapshot in --out")
    parser.add_argument("--eval-freq", type=positive, default=10_000,
                        help="timesteps per evaluation")
    parser.add_argument("--eval-episodes", type=positive, default=5,
                        help="held-out seeds per eval")
    parser.add_argument("--checkpoint-freq", type=positive, default=25_000,
                        help="timesteps per periodic snapshot")
    parser.add_argument("--termination-penalty", type=_penalty, default=0.0,
                        help="shaping, off by default: training reward -P on a crash step")
    add_progress(parser)
    parser.add_argument("--out", type=Path, required=True, help="run directory")


def run(args: argparse.Namespace) -> int:
    """Train, print the final held-out evaluation; 0 on success."""
    require(("torch", "stable_baselines3", "tensorboard"), "cinema train")
    from cinema_env.shotfile import ScenarioError, load

    try:
        load(args.scenario)
    except (ScenarioError, FileNotFoundError) as error:
        raise CommandError(str(error)) from None
    from controllers.rl_train import TrainConfig, train
    config = TrainConfig(
        algo=args.algo, out=args.out, scenario=args.scenario, steps=args.steps, seed=args.seed,
        n_envs=args.n_envs, dummy=args.dummy, resume=args.resume, eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes, checkpoint_freq=args.checkpoint_freq,
        progress_bar=progress_enabled(args), termination_penalty=args.termination_penalty,
    )
    record = train(config)
    summary = record["final_eval"]
    print(json.dumps({"command": record["command"], "wall_time_s": round(record["wall_time_s"], 1),
                      "final_eval": summary}, indent=2))
    return 0
