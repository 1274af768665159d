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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema demo``."""
    parser.add_argument("--scenario", default="house", help="library shot or YAML path")
    parser.add_argument("--policy", default="mpcc", help="policy name (see cinema bench)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--width", type=int, default=240, help="onboard view width in the video")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")


def run(args: argparse.Namespace) -> int:
    """Fly the shot with `cinema run`, writing video and report under --out."""
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    name = Path(args.scenario).stem
    run_args = parser.parse_args([
        args.scenario, "--policy", args.policy, "--seed", str(args.seed),
        "--width", str(args.width),
        "--video", str(args.out / f"{name}.mp4"), "--report", str(args.out / f"{name}.png"),
    ])
    return run_command.run(run_args)
