"""The numbers and plots of docs/rl.md: learning curves and a side-by-side evaluation.

``python -m controllers.rl_report curves RUN_DIR... --png PATH`` plots each run's evaluation
callback log (``evaluations.npz``: mean ± std of the per-drone return over the held-out seeds
at each evaluation). ``python -m controllers.rl_report sweep SWEEP_DIR --png PATH`` plots a
sweep's grid points (`controllers.sweep`): the mean over training seeds of each seed's
held-out return with its 95 % interval (Student t over seeds), against timesteps and against
wall time. ``python -m controllers.rl_report table --scenario dolly --seeds N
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


def seed_curves(runs: Sequence[Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timesteps (E,), wall times (S, E) s, returns (S, E)) of a grid point's seed runs: each
    run's mean held-out return at its evaluations, cut to the shortest run's E evaluations."""
    import json

    steps, walls, returns = [], [], []
    for run in runs:
        with np.load(run / "evaluations.npz") as log:
            steps.append(log["timesteps"])
            returns.append(log["results"].mean(axis=1))
        walls.append(np.asarray(json.loads((run / "run.json").read_text()).get(
            "curve_wall_time_s", [np.nan] * len(returns[-1])), dtype=float))
    n = min(len(r) for r in returns)
    return steps[0][:n], np.stack([w[:n] for w in walls]), np.stack([r[:n] for r in returns])


def plot_sweep(sweep_dir: Path, png: Path) -> None:
    """One line per grid point, shaded with the 95 % interval over training seeds, against
    timesteps (left) and mean wall time (right)."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.sweep import SUMMARY_FILE, t_interval_95

    summary = json.loads((sweep_dir / SUMMARY_FILE).read_text())
    figure, (by_steps, by_time) = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True,
                                               constrained_layout=True)
    for point in summary["points"]:
        steps, walls, returns = seed_curves([Path(r["out"]) for r in point["runs"]])
        mean = returns.mean(axis=0)
        bands = np.array([t_interval_95(list(column)) for column in returns.T])
        label = f"{point['point']} ({len(returns)} seeds)"
        for axes, x in ((by_steps, steps), (by_time, walls.mean(axis=0))):
            axes.plot(x, mean, marker="o", markersize=3, label=label)
            axes.fill_between(x, bands[:, 0], bands[:, 1], alpha=0.2)
    by_steps.set_xlabel("env steps (drone-steps)")
    by_time.set_xlabel("wall time (s)")
    by_steps.set_ylabel("held-out return per drone (env reward)")
    for axes in (by_steps, by_time):
        axes.grid(alpha=0.3)
    by_steps.legend(fontsize=8)
    figure.suptitle(f"{summary['algo']} on {summary['scenario']}: mean and 95 % interval")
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
    sweep = sub.add_parser("sweep", help="a sweep's learning curves with 95 % intervals (PNG)")
    sweep.add_argument("sweep_dir", type=Path)
    sweep.add_argument("--png", type=Path, required=True)
    table = sub.add_parser("table", help="Markdown evaluation table")
    table.add_argument("runs", nargs="*", type=Path)
    table.add_argument("--scenario", default="dolly")
    table.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args(argv)
    if args.what == "curves":
        plot_curves(args.runs, args.png)
    elif args.what == "sweep":
        plot_sweep(args.sweep_dir, args.png)
    else:
        print(comparison_table(args.scenario, args.runs, args.seeds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
