"""Training sweeps: seeds x hyperparameter grid, run locally or as Ray tasks, ranked.

`sweep` expands one `controllers.rl_train.TrainConfig` into a run per (grid point, seed), each in
its own run directory ``OUT/<point>/seed_<s>`` (``<point>`` is ``default`` or the overrides,
e.g. ``learning_rate=0.0001,n_steps=512``), runs them with the chosen executor and writes
``OUT/sweep.json``: per run the final held-out evaluation (the env's true return) and wall
time, per grid point the mean, standard deviation and 95 % interval (Student t) of the seeds'
final returns and the **median seed** (the run whose return is the median of its point's:
the one to commit), and the best point by mean return. Runs are independent and seeded, so a
Ray sweep gives the same runs as a local one (`controllers.executors`).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from controllers.executors import Executor, run_all
from controllers.rl_train import TrainConfig, train

SUMMARY_FILE = "sweep.json"


def grid_points(grid: dict[str, Sequence[float]]) -> list[tuple[tuple[str, float], ...]]:
    """Every combination of the grid's values as override tuples (one empty point for {})."""
    names = sorted(grid)
    return [tuple(zip(names, values, strict=True))
            for values in itertools.product(*(grid[n] for n in names))]


def point_label(overrides: tuple[tuple[str, float], ...]) -> str:
    """The folder name of a grid point."""
    return ",".join(f"{n}={v:g}" for n, v in overrides) or "default"


def t_interval_95(values: Sequence[float]) -> tuple[float, float]:
    """The 95 % confidence interval of the mean of `values` (Student t; NaNs for < 2)."""
    from scipy import stats

    n = len(values)
    if n < 2:
        return math.nan, math.nan
    mean, sem = float(np.mean(values)), float(np.std(values, ddof=1) / math.sqrt(n))
    half = float(stats.t.ppf(0.975, n - 1)) * sem
    return mean - half, mean + half


def _merged(base: tuple[tuple[str, float], ...],
            point: tuple[tuple[str, float], ...]) -> tuple[tuple[str, float], ...]:
    """The base run's overrides with the grid point's on top, sorted by name."""
    return tuple(sorted({**dict(base), **dict(point)}.items()))


def _final_return(record: dict[str, Any]) -> float:
    return float(record["final_eval"]["return_mean"])


def median_index(values: Sequence[float]) -> int:
    """The index of the median of `values` (the lower of the two middle ones for an even
    count)."""
    order = np.argsort(np.asarray(values), kind="stable")
    return int(order[(len(values) - 1) // 2])


def sweep(base: TrainConfig, seeds: Sequence[int], grid: dict[str, Sequence[float]],
          executor: Executor = "local", workers: int = 1) -> dict[str, Any]:
    """Run every (grid point, seed) of `base`; returns the summary saved as sweep.json."""
    if not seeds:
        raise ValueError("sweep needs at least one seed")
    points = grid_points(grid)
    configs = [
        dataclasses.replace(base, seed=seed, overrides=_merged(base.overrides, point),
                            progress_bar=False,
                            out=base.out / point_label(point) / f"seed_{seed}")
        for point in points for seed in seeds
    ]
    records = run_all(train, configs, executor, workers)
    summary_points = []
    for k, point in enumerate(points):
        runs = slice(k * len(seeds), (k + 1) * len(seeds))
        mine, point_configs = records[runs], configs[runs]
        returns = [_final_return(r) for r in mine]
        low, high = t_interval_95(returns)
        median = median_index(returns)
        summary_points.append({
            "point": point_label(point), "overrides": dict(point),
            "return_mean": float(np.mean(returns)), "return_std": float(np.std(returns)),
            "return_ci95": [low, high], "median_seed": int(seeds[median]),
            "median_run": str(point_configs[median].out),
            "runs": [{"seed": int(seed), "out": str(c.out), "final_return": ret,
                      "terminated_fraction": r["final_eval"]["terminated_fraction"],
                      "wall_time_s": r["wall_time_s"]}
                     for seed, c, r, ret in zip(seeds, point_configs, mine, returns,
                                                strict=True)],
        })
    best = max(summary_points, key=lambda p: cast(float, p["return_mean"]))
    summary = {"algo": base.algo, "scenario": base.scenario, "steps": base.steps,
               "executor": executor, "seeds": [int(s) for s in seeds], "points": summary_points,
               "best_point": best["point"]}
    base.out.mkdir(parents=True, exist_ok=True)
    (Path(base.out) / SUMMARY_FILE).write_text(json.dumps(summary, indent=2))
    return summary
