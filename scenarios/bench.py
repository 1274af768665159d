"""Run policies x scenarios x seeds and write results.json, results.md and plots.

All library scenarios and the default policies (mpcc, heuristic) when omitted. Metrics come
from the simulator's ground truth (`scenarios.metrics`). Executors: ``local`` (processes on
this machine) and ``ray`` (``--ray-address`` for a running cluster, else a local Ray runtime);
the same seeds give the same records with either, except wall-clock timings.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from scenarios.cli_options import (
    CommandError,
    add_progress,
    add_trusted,
    check_policies,
    comma_list,
    int_at_least,
    progress_enabled,
    require,
)
from scenarios.policies import DEFAULT_POLICIES, POLICY_NAMES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenarios", type=comma_list(str),
                        help="comma-separated library names, YAML paths or generated shots, "
                             "generated:A-B[:DRONES] for seeds A..B (default: all)")
    parser.add_argument("--policies", type=comma_list(str), default=list(DEFAULT_POLICIES),
                        help=f"comma-separated, from {', '.join(POLICY_NAMES)} or rl:PATH")
    parser.add_argument("--seeds", type=int_at_least(1), default=3,
                        help="number of seeds, 0..N-1")
    parser.add_argument("--out", type=Path, default=Path("runs/bench"), help="output directory")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="where episodes run: processes on this machine, or Ray")
    parser.add_argument("--ray-address", help="address of a running Ray cluster")
    parser.add_argument("--workers", type=int_at_least(1),
                        help="parallel episodes (default: CPU count)")
    parser.add_argument("--max-steps", type=int_at_least(1),
                        help="cut every episode after this many steps")
    parser.add_argument("--pose-noise", type=comma_list(float), metavar="M,DEG",
                        help="the drones' pose noise for every shot: position std (m) and "
                        "attitude std (degrees), e.g. 0.01,0.5 (default: each shot's own)")
    parser.add_argument("--masks", action="store_true",
                        help="measure other drones in the image from rendered segmentation masks")
    parser.add_argument("--solve-budget-ms", type=_budget_ms,
                        help="the MPCC's solve-time budget per control step in ms, 'inf' for "
                        "none: every metric then depends on the seed only, not on the "
                        "machine's load (default: the control period less 20 %%)")
    add_trusted(parser)
    add_progress(parser)


def _budget_ms(text: str) -> float:
    """An argparse type: a number of milliseconds > 0, or inf."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected milliseconds or 'inf', got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 ms (or inf), got {text}")
    return value


def _check(scenario_names: list[str], policies: list[str], trusted: bool) -> None:
    """CommandError for the first problem with the requested scenarios or policies, before any
    worker starts."""
    from cinema_env.shotfile import ScenarioError, load

    for name in scenario_names:
        try:
            load(name)
        except (ScenarioError, FileNotFoundError) as error:
            raise CommandError(str(error)) from None
    check_policies(policies, POLICY_NAMES, trusted)


def run(args: argparse.Namespace) -> int:
    require(("matplotlib",), "the report's plots")
    if args.executor == "ray":
        require(("ray",), "--executor ray")
    from cinema_env.procedural import expand_names
    from cinema_env.shotfile import names
    from scenarios.report import markdown_table, worst_drone_table, write_report
    from scenarios.suite import episode_specs, run_suite

    try:
        scenario_names = list(expand_names(",".join(args.scenarios))) if args.scenarios else names()
    except ValueError as error:
        raise CommandError(f"--scenarios: {error}") from None
    _check(scenario_names, args.policies, args.trusted)
    pose_noise = None
    if args.pose_noise is not None:
        if len(args.pose_noise) != 2 or min(args.pose_noise) < 0:
            raise CommandError("--pose-noise takes two numbers >= 0: position std (m), "
                               f"attitude std (degrees); got {args.pose_noise}")
        pose_noise = (args.pose_noise[0], math.radians(args.pose_noise[1]))
    specs = episode_specs(
        scenario_names, args.policies, range(args.seeds), max_steps=args.max_steps,
        masks=args.masks, trusted=args.trusted, pose_noise=pose_noise,
        solve_budget_s=None if args.solve_budget_ms is None else args.solve_budget_ms / 1e3,
    )
    started = time.perf_counter()
    records = run_suite(specs, args.executor, args.workers, args.ray_address,
                        progress=progress_enabled(args))
    config = {
        "scenarios": scenario_names, "policies": args.policies, "seeds": args.seeds,
        "executor": args.executor, "max_steps": args.max_steps, "masks": args.masks,
        "pose_noise": args.pose_noise,
        "solve_budget_ms": (
            "inf" if args.solve_budget_ms == math.inf else args.solve_budget_ms
        ),
        "wall_time_s": time.perf_counter() - started,
    }
    write_report(records, args.out, config)
    print(markdown_table(records))
    print(worst_drone_table(records))
    print(f"{len(records)} episodes in {config['wall_time_s']:.0f} s; report in {args.out}/")
    return 0
