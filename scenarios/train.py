"""Train a PPO or SAC baseline (stable-baselines3) on a shot and save it to a run directory.

``cinema train {ppo,sac} [--scenario NAME] [--steps N] [--seed S] [--n-envs N] [--resume]
[--set NAME=V[,V...]] [--seeds S,S,...] [--executor {local,ray}] [--workers N] --out PATH``.
A one-drone shot trains on `cinema_env/SingleDrone-v0`; a multi-drone shot trains one shared
policy for every drone (timesteps count drone-steps). With ``--seeds`` or a ``--set`` of
several values the command is a sweep (`controllers.sweep`): one run per seed and grid point
under PATH, run locally or as Ray tasks, summarised in PATH/sweep.json. See `controllers.rl_train`
for the run directory's contents and docs/rl.md for the committed runs.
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


def _setting(text: str) -> tuple[str, list[float]]:
    """An argparse type: NAME=V[,V...] with finite numbers."""
    name, equals, values = text.partition("=")
    try:
        numbers = [float(v) for v in values.split(",")]
    except ValueError:
        numbers = []
    if not (equals and name and numbers and all(math.isfinite(v) for v in numbers)):
        raise argparse.ArgumentTypeError(f"expected NAME=V[,V...] with numbers, got {text!r}")
    return name, numbers


def _seeds(text: str) -> list[int]:
    """An argparse type: comma-separated integers >= 0."""
    try:
        seeds = [int(v) for v in text.split(",")]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"expected distinct integers >= 0, got {text!r}")
    return seeds


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema train``."""
    positive = int_at_least(1)
    parser.add_argument("algo", choices=["ppo", "sac"], help="the learning algorithm")
    parser.add_argument("--scenario", default="dolly",
                        help="library shot name or YAML path; several one-drone shots, "
                             "comma-separated (generated:A-B:1 ranges), train as a mixture")
    parser.add_argument("--eval-scenario", default=None,
                        help="held-out evaluation shot(s) (default: --scenario)")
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
    parser.add_argument("--init-from", type=Path, default=None, metavar="RUN_DIR",
                        help="fine-tune: start from this run's policy network and observation "
                             "statistics (e.g. a `cinema imitate` run; same algorithm)")
    parser.add_argument("--critic-warmup", type=int_at_least(0), default=0, metavar="STEPS",
                        help="with --init-from (PPO): train only the value network for the "
                             "first STEPS timesteps")
    parser.add_argument("--termination-penalty", type=_penalty, default=0.0,
                        help="shaping, off by default: training reward -P on a crash step")
    parser.add_argument("--training-reward", choices=["env", "log"], default="env",
                        help="what the learner's update sees: the env's reward, or log: "
                             "-log(1 + step cost), early ends and crashes alike "
                             "(reported returns are the env's)")
    parser.add_argument("--set", type=_setting, action="append", default=[], dest="settings",
                        metavar="NAME=V[,V...]",
                        help="hyperparameter override; several values make a grid search")
    parser.add_argument("--seeds", type=_seeds, default=None,
                        help="a sweep over these seeds (replaces --seed)")
    parser.add_argument("--executor", choices=["local", "ray"], default="local",
                        help="where a sweep's runs go: this machine's processes or Ray tasks")
    parser.add_argument("--workers", type=positive, default=1, help="a sweep's runs at once")
    add_progress(parser)
    parser.add_argument("--out", type=Path, required=True, help="run directory")


def run(args: argparse.Namespace) -> int:
    """Train, print the final held-out evaluation; 0 on success."""
    require(("torch", "stable_baselines3", "tensorboard"), "cinema train")
    from cinema_env.procedural import expand_names
    from cinema_env.shotfile import ScenarioError, load

    try:
        for name in dict.fromkeys(expand_names(args.scenario)
                                  + expand_names(args.eval_scenario or "")):
            load(name)
    except (ScenarioError, FileNotFoundError, ValueError) as error:
        raise CommandError(str(error)) from None
    if args.critic_warmup and (args.init_from is None or args.algo != "ppo"):
        raise CommandError("--critic-warmup trains a fine-tuned PPO's value network first: "
                           "it needs ppo and --init-from")
    if args.init_from is not None and not (args.init_from / "run.json").is_file():
        raise CommandError(f"--init-from {args.init_from}: not a run directory (no run.json)")
    from controllers.rl_train import TrainConfig, train

    grid = dict(args.settings)
    if len(grid) != len(args.settings):
        raise CommandError("--set names a hyperparameter twice")
    single = {name: values[0] for name, values in grid.items() if len(values) == 1}
    try:
        config = TrainConfig(
            algo=args.algo, out=args.out, scenario=args.scenario, steps=args.steps,
            seed=args.seed, n_envs=args.n_envs, dummy=args.dummy, resume=args.resume,
            eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
            checkpoint_freq=args.checkpoint_freq, progress_bar=progress_enabled(args),
            termination_penalty=args.termination_penalty, eval_scenario=args.eval_scenario,
            training_reward=args.training_reward, critic_warmup=args.critic_warmup,
            overrides=tuple(sorted(single.items())), init_from=args.init_from,
        )
        TrainConfig(algo=args.algo, out=args.out, overrides=tuple(
            (name, values[0]) for name, values in grid.items()))
    except ValueError as error:
        raise CommandError(f"--set: {error}") from None
    if args.seeds is not None or len(single) < len(grid) or args.executor == "ray":
        if args.resume:
            raise CommandError("--resume continues one run; it cannot be combined with a sweep")
        from controllers.sweep import sweep

        if args.executor == "ray":
            require(("ray",), "cinema train --executor ray")
        summary = sweep(config, args.seeds or [args.seed], grid, args.executor, args.workers)
        print(json.dumps(summary, indent=2))
        return 0
    record = train(config)
    summary = record["final_eval"]
    print(json.dumps({"command": record["command"], "wall_time_s": round(record["wall_time_s"], 1),
                      "final_eval": summary}, indent=2))
    return 0
