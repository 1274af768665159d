"""Closed-loop MPCC benchmark in the PyBullet env: solve times, safety and shot quality.

For each number of drones d (the first d drones of the smallest of the library shots
``four_drones``, ``six_drones`` and ``eight_drones`` that has d: actors walking side by side,
pairs of rails that cross and force avoidance, cranes above; N = 20) and each solver,
the env runs `steps` control steps under `MPCCPolicy`. Reported per run:
solve_ms_* over every drone solve that ran (median, p95, max; a turn the solve-time budget
skipped is none), step_ms_median for one whole control
step of Algorithm 2 (all drones planning in sequence), solve_cpu_ms_median and
step_cpu_ms_median the same in the calling thread's CPU time (on a shared machine the load
inflates wall time far more than CPU time), collisions (steps with a physical
contact), min_separation_m between drone centres, framing_error_px_median over framed
subjects, contour_error_m_rms, closed_loop_cost (sum over steps and drones of the env's cost
total), fallbacks (drone steps that did not apply a fresh plan) and fallback_reasons (their
count per `controllers.base.FaultReason`).

``--scenario NAME`` benchmarks another library shot (or YAML path) instead, for instance
``house`` or ``clutter`` with their static obstacles and occlusion terms;
solve_ms_median_per_drone gives each drone's median.

``--cooperation priority`` replaces Algorithm 2's sequential consensus by priority planning
(drone i avoids and keeps out of the images of only drones 0..i-1, with every cost term kept;
paper Fig. 4), for comparison.
The command line is ``cinema bench-mpcc`` (`scenarios.bench_mpcc`); with ``--json`` it prints
``{"results": [...]}``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import Scenario
from cinema_env.shotfile import load
from controllers.mpcc import MPCCPolicy
from controllers.names import SOLVER_NAMES, Cooperation, SolverName

BENCHMARK_SCENARIOS = ("four_drones", "six_drones", "eight_drones")


def benchmark_scenario(n_drones: int, name: str | None = None) -> Scenario:
    """The first `n_drones` drones of the library shot or YAML path `name`; None: of the
    smallest of `BENCHMARK_SCENARIOS` that has that many."""
    candidates = BENCHMARK_SCENARIOS if name is None else (name,)
    for candidate in candidates:
        scenario = load(candidate)
        if 1 <= n_drones <= len(scenario.drones):
            events = tuple(e for e in scenario.events if e.drone < n_drones)
            return dataclasses.replace(scenario, drones=scenario.drones[:n_drones], events=events)
    raise ValueError(f"drones must be in [1, {len(scenario.drones)}], got {n_drones}")


def run_one(
    n_drones: int, solver: SolverName, steps: int, seed: int = 0, rti_steps: int = 1,
    cooperation: Cooperation = "sequential", scenario_name: str | None = None,
) -> dict[str, Any]:
    """One closed-loop run; the solver is built (or taken from the cache) before timing."""
    scenario = benchmark_scenario(n_drones, scenario_name)
    policy = MPCCPolicy(
        scenario, solver=solver, horizon=20, rti_steps=rti_steps, cooperation=cooperation
    )
    env = CinemaParallelEnv(scenario)
    observations, _ = env.reset(seed=seed)
    policy.reset(seed)
    solve_ms, solve_cpu_ms, step_ms, step_cpu_ms, framing, contour = [], [], [], [], [], []
    per_drone: dict[str, list[float]] = {a: [] for a in env.possible_agents}
    per_drone_cpu: dict[str, list[float]] = {a: [] for a in env.possible_agents}
    collisions, fallbacks, cost = 0, 0, 0.0
    reasons: dict[str, int] = {}
    min_separation = np.inf
    for _ in range(steps):
        start, cpu_start = time.perf_counter(), time.thread_time()
        actions = policy.act(observations)
        step_ms.append(1e3 * (time.perf_counter() - start))
        step_cpu_ms.append(1e3 * (time.thread_time() - cpu_start))
        for agent, stats in policy.last_stats.items():
            if stats.solve_time_s > 0:  # (a turn the solve-time budget skipped solved nothing)
                solve_ms.append(1e3 * stats.solve_time_s)
                solve_cpu_ms.append(1e3 * stats.solve_cpu_s)
                per_drone[agent].append(1e3 * stats.solve_time_s)
                per_drone_cpu[agent].append(1e3 * stats.solve_cpu_s)
            fallbacks += stats.fallback != "none"
            if stats.fallback_reason:
                reasons[stats.fallback_reason] = reasons.get(stats.fallback_reason, 0) + 1
        observations, _, terminations, truncations, infos = env.step(actions)
        positions = np.array([info["true_state"][:3] for info in infos.values()])
        for i in range(len(positions)):
            for j in range(i + 1, len(positions)):
                min_separation = min(
                    min_separation, float(np.linalg.norm(positions[i] - positions[j]))
                )
        collisions += any(info["collisions"] for info in infos.values())
        for info in infos.values():
            cost += info["costs"]["total"]
            metrics = info["metrics"]
            framing.extend(np.asarray(metrics["framing_error_px"])[metrics["framed"]].tolist())
            contour.append(info["metrics"]["contour_error_m"])
        if any(terminations.values()) or any(truncations.values()):
            break
    env.close()
    return {
        "scenario": scenario.name,
        "drones": n_drones,
        "solver": solver,
        "rti_steps": rti_steps if solver == "rti" else None,
        "cooperation": cooperation,
        "steps": len(step_ms),
        "solve_ms_median": float(np.median(solve_ms)),
        "solve_ms_p95": float(np.percentile(solve_ms, 95)),
        "solve_ms_max": float(np.max(solve_ms)),
        "solve_ms_median_per_drone": _medians(per_drone),
        "solve_cpu_ms_median": float(np.median(solve_cpu_ms)),
        "solve_cpu_ms_median_per_drone": _medians(per_drone_cpu),
        "step_ms_median": float(np.median(step_ms)),
        "step_cpu_ms_median": float(np.median(step_cpu_ms)),
        "collisions": int(collisions),
        "min_separation_m": float(min_separation) if n_drones > 1 else None,
        "framing_error_px_median": float(np.median(framing)) if framing else None,
        "contour_error_m_rms": float(np.sqrt(np.mean(np.square(contour)))),
        "closed_loop_cost": float(cost),
        "fallbacks": int(fallbacks),
        "fallback_reasons": reasons,
    }


def _medians(times: dict[str, list[float]]) -> dict[str, float]:
    """Each agent's median (nan where it has none)."""
    return {a: float(np.median(t)) if t else float("nan") for a, t in times.items()}


def benchmark_runs(drones: Sequence[int], solvers: Sequence[SolverName], nlp_max_drones: int
                   ) -> list[tuple[int, SolverName]]:
    """The (drones, solver) runs in order: every RTI run, the full-NLP solvers up to
    `nlp_max_drones` drones."""
    return [(d, s) for d in drones for s in solvers if s == "rti" or d <= nlp_max_drones]


def run_benchmark(
    drones: Sequence[int] = (1, 2, 3, 4, 6, 8), solvers: Sequence[SolverName] = SOLVER_NAMES,
    steps: int = 300, rti_steps: int = 1, cooperation: Cooperation = "sequential",
    progress: bool = False, nlp_max_drones: int = 4, scenario_name: str | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """Every (drones, solver) combination, the full-NLP solvers (fatrop, ipopt: the reference,
    0.1-0.5 s per control step beyond four drones) only up to `nlp_max_drones`; `steps`
    control steps each (30 Hz: 300 = 10 s). `progress` draws a bar on stderr, one tick per
    run."""
    runs = benchmark_runs(drones, solvers, nlp_max_drones)
    results = []
    for d, s in tqdm(runs, desc="bench-mpcc", unit="run", disable=not progress):
        results.append(run_one(d, s, steps, 0, rti_steps, cooperation, scenario_name))
    return {"results": results}


def plot_timings(results: list[dict[str, Any]], path: Path) -> None:
    """Solve time per drone (median, p95 whiskers) and planning time per control step against
    the number of drones, one line per solver, log scale (as the paper's Fig. 7)."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (solve_axis, step_axis) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for solver in dict.fromkeys(r["solver"] for r in results):
        rows = sorted((r for r in results if r["solver"] == solver), key=lambda r: r["drones"])
        drones = [r["drones"] for r in rows]
        median = np.array([r["solve_ms_median"] for r in rows])
        p95 = np.array([r["solve_ms_p95"] for r in rows])
        solve_axis.errorbar(drones, median, yerr=[np.zeros_like(median), p95 - median],
                            marker="o", capsize=3, label=solver)
        step_axis.plot(drones, [r["step_ms_median"] for r in rows], marker="o", label=solver)
    counts = sorted({r["drones"] for r in results})
    for axis, title in ((solve_axis, "solve per drone (median, p95)"),
                        (step_axis, "Algorithm 2 step, all drones (median)")):
        axis.set_yscale("log")
        axis.set_xticks(counts)
        axis.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        axis.set_xlabel("drones")
        axis.set_ylabel("ms")
        axis.set_title(title)
        axis.grid(True, which="both", alpha=0.3)
        axis.legend()
    step_axis.axhline(1e3 / 30, color="grey", linestyle="--", linewidth=1)
    step_axis.annotate("30 Hz control period", (1, 1e3 / 30), fontsize=8, color="grey",
                       xytext=(0, 3), textcoords="offset points")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)

