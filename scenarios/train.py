"""Train a PPO or SAC baseline (stable-baselines3) on a shot and save it to a run directory.

``cinema train {ppo,sac} [--scenario NAME] [--steps N] [--seed S] [--n-envs N] [--resume]
--out PATH``. A one-drone shot trains on `cinema_env/SingleDrone-v0`; a multi-drone shot trains
one shared policy for every drone (timesteps count drone-steps). See `controllers.rl` for the
run directory's contents and docs/rl.md for the committed runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema train``."""
    parser.add_argument("algo", choices=["ppo", "sac"], help="the learning algorithm")
    parser.add_argument("--scenario", default="dolly", help="library shot name or YAML path")
    parser.add_argument("--steps", type=int, default=100_000, help="total timesteps")
    parser.add_argument("--seed", type=int, default=0, help="seed of networks and episodes")
    parser.add_argument("--n-envs", type=int, default=2, help="env copies (subprocesses)")
    parser.add_argument("--dummy", action="store_true", help="DummyVecEnv (no subprocesses)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the latest snapshot in --out")
    parser.add_argument("--eval-freq", type=int, default=10_000, help="timesteps per evaluation")
    parser.add_argument("--eval-episodes", type=int, default=5, help="held-out seeds per eval")
    parser.add_argument("--checkpoint-freq", type=int, default=25_000,
                        help="timesteps per periodic snapshot")
    parser.add_argument("--termination-penalty", type=float, default=0.0,
                        help="shaping, off by default: training reward -P on a crash step")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", type=Path, required=True, help="run directory")


def run(args: argparse.Namespace) -> int:
    """Train, print the final held-out evaluation; 0 on success."""
    from controllers.rl import TrainConfig, train

    for name in ("steps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        if getattr(args, name) < 1:
            print(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
            return 2
    if not args.termination_penalty >= 0:
        print(f"--termination-penalty must be >= 0, got {args.termination_penalty}")
        return 2
    config = TrainConfig(
        algo=args.algo, out=args.out, scenario=args.scenario, steps=args.steps, seed=args.seed,
        n_envs=args.n_envs, dummy=args.dummy, resume=args.resume, eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes, checkpoint_freq=args.checkpoint_freq,
        progress_bar=not args.no_progress, termination_penalty=args.termination_penalty,
    )
    record = train(config)
    summary = record["final_eval"]
    print(json.dumps({"command": record["command"], "wall_time_s": round(record["wall_time_s"], 1),
                      "final_eval": summary}, indent=2))
    return 0
