"""Run policies x scenarios x seeds and write results.json, results.md and plots.

All library scenarios and the default policies (mpcc, heuristic) when omitted. Metrics come
from the simulator's ground truth (`scenarios.metrics`). Executors: ``local`` (processes on
this machine) and ``ray`` (``--ray-address`` for a running cluster, else a local Ray runtime);
the same seeds give the same records with either, except wall-clock timings.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from scenarios.loader import ScenarioError, load, names
from scenarios.policies import DEFAULT_POLICIES, POLICY_NAMES
from scenarios.report import markdown_table, worst_drone_table, write_report
from scenarios.suite import episode_specs, run_suite


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenarios", help="comma-separated names or paths (default: all)")
    parser.add_argument(
        "--policies", help=f"comma-separated (default: {','.join(DEFAULT_POLICIES)})"
    )
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds, 0..N-1")
    parser.add_argument("--out", type=Path, default=Path("runs/bench"), help="output directory")
    parser.add_argument("--executor", choices=("local", "ray"), default="local")
    parser.add_argument("--ray-address", help="address of a running Ray cluster")
    parser.add_argument("--workers", type=int, help="parallel episodes (default: CPU count)")
    parser.add_argument("--max-steps", type=int, help="cut every episode after this many steps")
    parser.add_argument("--masks", action="store_true",
                        help="measure other drones in the image from rendered segmentation masks")
    parser.add_argument("--trusted", action="store_true",
                        help="allow rl:PATH checkpoints from outside checkpoints/")


def _check(scenario_names: list[str], policies: list[str]) -> str | None:
    """The first problem with the requested scenarios or policies, before any worker starts."""
    for name in scenario_names:
        try:
            load(name)
        except (ScenarioError, FileNotFoundError) as error:
            return str(error)
    for policy in policies:
        if not (policy in POLICY_NAMES or policy.startswith("rl:")):
            return f"unknown policy {policy!r}; known: {', '.join(POLICY_NAMES)} or rl:PATH"
    return None


def run(args: argparse.Namespace) -> int:
    scenario_names = args.scenarios.split(",") if args.scenarios else names()
    policies = args.policies.split(",") if args.policies else list(DEFAULT_POLICIES)
    problem = _check(scenario_names, policies)
    if problem is not None:
        print(f"cinema bench: {problem}", file=sys.stderr)
        return 2
    specs = episode_specs(
        scenario_names, policies, range(args.seeds), max_steps=args.max_steps, masks=args.masks,
        trusted=args.trusted,
    )
    started = time.perf_counter()
    records = run_suite(specs, args.executor, args.workers, args.ray_address)
    config = {
        "scenarios": scenario_names, "policies": policies, "seeds": args.seeds,
        "executor": args.executor, "max_steps": args.max_steps, "masks": args.masks,
        "wall_time_s": time.perf_counter() - started,
    }
    write_report(records, args.out, config)
    print(markdown_table(records))
    print(worst_drone_table(records))
    print(f"{len(records)} episodes in {config['wall_time_s']:.0f} s; report in {args.out}/")
    return 0
