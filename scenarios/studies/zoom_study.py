"""The zoom trade-off study's per-drone table: `python -m scenarios.studies.zoom_study`.

Flies `zoom_coverage.yaml` with the zooming MPCC (``mpcc``) and the same MPCC planning the
front drone as a fixed lens (``mpcc-fixedlens``) for each seed, without a solve-time budget
(every drone solves every step, so a loaded machine changes timings, not the flight), and
prints per policy and drone the medians over seeds of: framing error (px, median over the
take), other drones in the image (% of steps), zoom factor (median and largest), and the RTI
solve time per drone (ms): wall time and the solving thread's CPU time (`time.thread_time`,
what the solve costs on an idle core), with the load average before and after.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

STUDY = Path(__file__).parent / "zoom_coverage.yaml"


class _TimedSolver:
    """A solver whose `solve` calls are timed in wall and thread CPU time (s)."""

    def __init__(self, solver: Any) -> None:
        self.solver, self.problem = solver, solver.problem
        self.wall_s: list[float] = []
        self.cpu_s: list[float] = []

    def solve(self, *args: Any) -> Any:
        wall, cpu = time.perf_counter(), time.thread_time()
        result = self.solver.solve(*args)
        self.cpu_s.append(time.thread_time() - cpu)
        self.wall_s.append(time.perf_counter() - wall)
        return result


def fly(policy_name: str, seed: int, steps: int | None) -> dict[str, dict[str, float]]:
    """One episode's per-drone figures: ``mpcc`` zooms, ``mpcc-fixedlens`` does not."""
    from cinema_env.env import CinemaParallelEnv
    from cinema_env.shotfile.loader import load
    from controllers.base import FixedLens
    from controllers.mpcc import MPCCPolicy, SolverCache
    from scenarios.policies import without_zoom

    scenario = load(STUDY)
    zooming = [f"drone_{i}" for i, d in enumerate(scenario.drones) if d.zoom is not None]
    cache, timed = SolverCache(), []

    def timed_get(config: Any, name: Any) -> _TimedSolver:
        timed.append(_TimedSolver(SolverCache.get(cache, config, name)))
        return timed[-1]

    cache.get = timed_get  # type: ignore[method-assign]
    planned = scenario if policy_name == "mpcc" else without_zoom(scenario)
    policy: Any = MPCCPolicy(planned, solve_budget_s=math.inf, cache=cache)
    if policy_name == "mpcc-fixedlens":
        policy = FixedLens(policy, zooming)
    env = CinemaParallelEnv(scenario)
    observations, _ = env.reset(seed=seed)
    policy.reset(seed)
    agents = env.possible_agents
    framing: dict[str, list[float]] = {a: [] for a in agents}
    in_image: dict[str, list[bool]] = {a: [] for a in agents}
    zoom: dict[str, list[float]] = {a: [] for a in agents}
    while env.agents and (steps is None or len(zoom[agents[0]]) < steps):
        observations, _, _, _, infos = env.step(policy.act(observations))
        for a in agents:
            metrics = infos[a]["metrics"]
            framing[a].append(float(np.max(metrics["framing_error_px"][metrics["framed"]])))
            in_image[a].append(bool(metrics["drones_in_view"]))
            zoom[a].append(infos[a]["zoom"])
    env.close()
    return {
        a: {
            "framing_px": float(np.median(framing[a])),
            "drone_in_image_pct": 100.0 * float(np.mean(in_image[a])),
            "zoom_median": float(np.median(zoom[a])),
            "zoom_max": float(np.max(zoom[a])),
            "solve_ms_wall": 1e3 * float(np.median(t.wall_s)),
            "solve_ms_cpu": 1e3 * float(np.median(t.cpu_s)),
        }
        for a, t in zip(agents, timed, strict=True)
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=None, help="cut each episode (default: all)")
    parser.add_argument("--policies", default="mpcc,mpcc-fixedlens",
                        help="comma-separated, from mpcc and mpcc-fixedlens")
    args = parser.parse_args(argv)
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    columns = ("framing_px", "drone_in_image_pct", "zoom_median", "zoom_max", "solve_ms_wall",
               "solve_ms_cpu")
    print("| policy | drone | " + " | ".join(columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for name in args.policies.split(","):
        runs = [fly(name, seed, args.steps) for seed in range(args.seeds)]
        for agent in runs[0]:
            values = [float(np.median([r[agent][c] for r in runs])) for c in columns]
            print(f"| {name} | {agent} | " + " | ".join(f"{v:.2f}" for v in values) + " |")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
