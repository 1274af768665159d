"""Fly the flagship shot: two MPCC camera drones film two actors walking through a house.

The paper's Fig. 8 set-up (library scenario `house`): each drone runs the MPCC of eq. 8 with
Algorithm 2's sequential consensus in the PyBullet world; the demo prints every drone's
ground-truth metrics (framing error in px, time in frame, rail contour error, separations,
solve times) and writes a top view of the trajectories.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.report import plot_top_views
from scenarios.suite import EpisodeSpec, run_episode

SHOWN = (
    ("framing_error_px_median", "framing px (median)"),
    ("in_frame_fraction", "in frame"),
    ("contour_error_m_rms", "contour m (RMS)"),
    ("min_drone_separation_m", "min drone sep. m"),
    ("min_actor_separation_m", "min actor sep. m"),
    ("collisions", "collisions"),
    ("solve_ms_median", "solve ms (median)"),
    ("fallbacks", "fallbacks"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema demo``."""
    parser.add_argument("--scenario", default="house", help="library shot or YAML path")
    parser.add_argument("--policy", default="mpcc", help="policy name (see cinema bench)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")


def run(args: argparse.Namespace) -> int:
    """Fly the shot, print the metrics table, write the top view; 0 on success."""
    print(f"flying '{args.scenario}' with policy '{args.policy}' (seed {args.seed}) ...")
    record = run_episode(EpisodeSpec(args.scenario, args.policy, args.seed))
    drones = record["drones"]
    print(f"{'metric':<22}" + "".join(f"{agent:>12}" for agent in drones))
    for key, label in SHOWN:
        print(f"{label:<22}" + "".join(f"{m[key]:>12.3g}" for m in drones.values()))
    steps = int(next(iter(drones.values()))["steps"])
    print(f"{steps} control steps in {record['wall_time_s']:.1f} s wall time")
    args.out.mkdir(parents=True, exist_ok=True)
    plot_top_views([record], args.out / "top_view.png")
    print(f"top view: {args.out / 'top_view.png'}")
    return 0
