"""The numbers and plots of docs/rl.md: learning curves and a side-by-side evaluation.

``python -m controllers.rl_report curves RUN_DIR... --png PATH`` plots each run's evaluation
callback log (``evaluations.npz``: mean ± std of the per-drone return over the held-out seeds
at each evaluation). ``python -m controllers.rl_report table --scenario dolly --seeds N
RUN_DIR...`` evaluates every run, the heuristic and the hover baselines with
`controllers.evaluation.evaluate_policy_on` on the first N held-out seeds and prints a Markdown
table.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cinema_env.env import resolve_scenario
from controllers.base import HoverPolicy, Policy
from controllers.evaluation import evaluate_policy_on, summarize
from controllers.heuristic import HeuristicPolicy
from controllers.rl import RLPolicy
from controllers.vec_adapter import held_out_seeds


def plot_curves(runs: Sequence[Path], png: Path) -> None:
    """One line per run (label: its directory name), shaded ± one std over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6.4, 3.6), constrained_layout=True)
    for run in runs:
        with np.load(run / "evaluations.npz") as log:
            steps, results = log["timesteps"], log["results"]
        mean, std = results.mean(axis=1), results.std(axis=1)
        axes.plot(steps, mean, marker="o", markersize=3, label=run.name)
        axes.fill_between(steps, mean - std, mean + std, alpha=0.2)
    axes.set_xlabel("timesteps (drone-steps)")
    axes.set_ylabel("held-out return per drone (env reward)")
    axes.grid(alpha=0.3)
    axes.legend()
    png.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png, dpi=110)
    plt.close(figure)


def comparison_table(scenario: str, runs: Sequence[Path], n_seeds: int) -> str:
    """Markdown rows: each run, the heuristic and hover, on the first `n_seeds` held-out seeds."""
    shot = resolve_scenario(scenario)
    policies: list[tuple[str, Policy]] = [(run.name, RLPolicy(run)) for run in runs]
    policies += [
        ("heuristic", HeuristicPolicy(shot)),
        ("hover", HoverPolicy(len(shot.actors), len(shot.drones))),
    ]
    lines = [
        "| policy | return (mean ± std) | framing error px | in frame | abs. distance error m "
        "| abs. contour error m | crashed |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, policy in policies:
        s = summarize(evaluate_policy_on(shot, policy, held_out_seeds(n_seeds)))
        lines.append(
            f"| {name} | {s['return_mean']:.1f} ± {s['return_std']:.1f} "
            f"| {s['framing_error_px']:.1f} | {s['in_frame_fraction']:.2f} "
            f"| {s['abs_distance_error_m']:.2f} | {s['abs_contour_error_m']:.2f} "
            f"| {s['terminated_fraction']:.0%} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, make the plot or print the table; 0 on success."""
    parser = argparse.ArgumentParser(prog="python -m controllers.rl_report")
    sub = parser.add_subparsers(dest="what", required=True)
    curves = sub.add_parser("curves", help="learning curves PNG")
    curves.add_argument("runs", nargs="+", type=Path)
    curves.add_argument("--png", type=Path, required=True)
    table = sub.add_parser("table", help="Markdown evaluation table")
    table.add_argument("runs", nargs="*", type=Path)
    table.add_argument("--scenario", default="dolly")
    table.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args(argv)
    if args.what == "curves":
        plot_curves(args.runs, args.png)
    else:
        print(comparison_table(args.scenario, args.runs, args.seeds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
