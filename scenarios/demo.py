"""Fly the flagship shot: two MPCC camera drones film two actors walking through a house.

The paper's Fig. 8 set-up (library scenario `house`): each drone runs the MPCC of eq. 8 with
Algorithm 2's sequential consensus in the PyBullet world. The demo is `cinema run` with the
outputs a newcomer wants to look at: it prints every drone's ground-truth metrics and writes
the real-time-cut video (overview with rails and planned horizons, each onboard view with its
framing targets) and the episode report (top view, framing error, solve times) under --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scenarios import run as run_command
from scenarios.cli_options import add_progress, add_trusted, int_at_least
from scenarios.policies import POLICY_NAMES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema demo``."""
    parser.add_argument("--scenario", default="house", help="library shot or YAML path")
    parser.add_argument("--policy", default="mpcc",
                        help=f"one of {', '.join(POLICY_NAMES)} or rl:PATH")
    parser.add_argument("--seed", type=int, default=0, help="seed of noise and random actors")
    parser.add_argument("--width", type=int_at_least(16), default=240,
                        help="onboard view width in the video (px)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    add_trusted(parser)
    add_progress(parser)


def run(args: argparse.Namespace) -> int:
    """Fly the shot with `cinema run`, writing video and report under --out."""
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    name = Path(args.scenario).stem
    run_args = parser.parse_args([
        args.scenario, "--policy", args.policy, "--seed", str(args.seed),
        "--width", str(args.width),
        "--video", str(args.out / f"{name}.mp4"), "--report", str(args.out / f"{name}.png"),
        *(["--trusted"] if args.trusted else []), *(["--no-progress"] if args.no_progress else []),
    ])
    return run_command.run(run_args)
