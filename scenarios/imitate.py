"""Imitate the MPCC (behaviour cloning + DAgger) into an SB3 policy saved as a run directory.

``cinema imitate [--scenarios NAMES] [--learner {ppo,sac}] [--rounds R] [--episodes-per-round
E] [--epochs N] [--seed S] [--eval-scenario NAME] --out PATH``. NAMES is comma-separated and may
hold procedural seed ranges (``generated:0-49:1``: seeds 0..49, one drone). The run directory
loads as ``rl:PATH`` like a `cinema train` run; see `controllers.imitation`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scenarios.cli_options import (
    CommandError,
    add_progress,
    int_at_least,
    progress_enabled,
    require,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema imitate``."""
    positive, natural = int_at_least(1), int_at_least(0)
    parser.add_argument("--scenarios", default="dolly",
                        help="training shots, comma-separated (generated:A-B[:DRONES] ranges)")
    parser.add_argument("--learner", choices=["ppo", "sac"], default="ppo",
                        help="the SB3 policy class that is fitted (for fine-tuning with it)")
    parser.add_argument("--rounds", type=natural, default=4, help="DAgger rounds after cloning")
    parser.add_argument("--episodes-per-round", type=positive, default=6,
                        help="episodes flown per round")
    parser.add_argument("--epochs", type=positive, default=30, help="fit epochs per round")
    parser.add_argument("--seed", type=int, default=0, help="seed of networks and episodes")
    parser.add_argument("--eval-scenario", default=None,
                        help="held-out check after every round (default: the first shot)")
    parser.add_argument("--eval-episodes", type=natural, default=3,
                        help="held-out seeds per check")
    add_progress(parser)
    parser.add_argument("--out", type=Path, required=True, help="run directory")


def run(args: argparse.Namespace) -> int:
    """Imitate, print the rounds' record; 0 on success."""
    require(("torch", "stable_baselines3"), "cinema imitate")
    from cinema_env.procedural import expand_names
    from cinema_env.shotfile import ScenarioError, load

    try:
        names = expand_names(args.scenarios)
        for name in dict.fromkeys((*names, *([args.eval_scenario] if args.eval_scenario else []))):
            load(name)
    except (ScenarioError, FileNotFoundError, ValueError) as error:
        raise CommandError(str(error)) from None
    if not names:
        raise CommandError("--scenarios names no shot")
    from controllers.imitation import ImitationConfig, common_layout, imitate

    try:
        common_layout(names)
        config = ImitationConfig(
            out=args.out, scenarios=names, learner=args.learner, rounds=args.rounds,
            episodes_per_round=args.episodes_per_round, epochs=args.epochs, seed=args.seed,
            eval_scenario=args.eval_scenario, eval_episodes=args.eval_episodes,
            progress_bar=progress_enabled(args),
        )
    except ValueError as error:
        raise CommandError(str(error)) from None
    record = imitate(config)
    print(json.dumps({"command": record["command"], "wall_time_s": round(record["wall_time_s"], 1),
                      "rounds": record["rounds"]}, indent=2))
    return 0
