"""Measure env steps per second against a bare PyBullet loop over the same bodies.

For 1, 2, 4 and 8 drones with 2 walking actors, 240 Hz physics and 30 Hz control, the env is
stepped with small random actions around zero (the zero action is a level hover), without
rendering; resets are timed separately and excluded from the step rate (the median of 20
resets after the first, which builds the client). The bare loop
(`cinema_env.sim.bare_loop_steps_per_s`) builds the same bodies and substeps and only makes the
World's two wrench calls per drone (force and torque) and steps the physics: no inner loop,
state read-out, contacts or actor motion. The floor loop (`cinema_env.sim.
floor_loop_steps_per_s`) adds only the PyBullet calls the World's physics loop cannot do
without (actor poses, per-drone state reads, one contact query per physics step): no env can
beat it while those calls go through Python, so ``floor_ratio`` (floor / bare) bounds
``ratio`` for the World's Python physics loop (its tick plugin makes them from C instead).
The world loop (`cinema_env.sim.world_loop_steps_per_s`) is `World.step` alone, as the env
runs it (the tick plugin where it builds): the physics and per-control-step work that every
env on this World pays; ``world_ratio`` (world / bare) bounds ``ratio``, and env / world
is what the env's own work (observations, reward, Kalman filters, infos) costs. Beside the
rate, ``env_median_us`` is the median wall time of one env step and ``env_cpu_us`` the CPU
time (`time.process_time`) per env step: on a loaded machine both move less than the rate,
which other processes' preemptions lower. With
``--repeats N`` every row is measured N times (seeds 0 … N-1, each run timing the env and the
three loops back to back) and each rate, step time and the reset time is the median over the
runs, the
ratios those medians' ratios: on a noisy machine, a steadier figure than one run. A progress
bar goes to stderr (none with ``--no-progress`` or when stderr is not a terminal). Prints a
table, or JSON with ``--json``: ``{"results": [{"drones": 4,
"actors": 2, "env_steps_per_s": ..., "bare_steps_per_s": ..., "ratio": ..., "reset_ms": ...,
"floor_steps_per_s": ..., "floor_ratio": ..., "world_steps_per_s": ..., "world_ratio": ...,
"env_median_us": ..., "env_cpu_us": ...}, ...]}``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from typing import TYPE_CHECKING

from scenarios.cli_options import add_progress, comma_list, int_at_least, progress_enabled

if TYPE_CHECKING:
    from cinema_env.scene import Scenario


def benchmark_scenario(n_drones: int, n_actors: int = 2) -> Scenario:
    """Drones on parallel 20 m rails 3 m apart beside actors walking along them."""
    from cinema_env.scene import (
        ActorSpec,
        DroneSpec,
        FlightVolume,
        FramingTarget,
        Scenario,
        Shot,
        WaypointMotion,
    )

    drones = tuple(
        DroneSpec(
            f"cam{i}", (0.0, -4.0 - 3.0 * i, 2.0),
            Shot(
                ((0.0, -4.0 - 3.0 * i, 2.0), (20.0, -4.0 - 3.0 * i, 2.0)),
                tuple(FramingTarget(k, (428.0, 240.0), 5.0) for k in range(n_actors)), 0.1,
            ),
            start_yaw_rad=math.pi / 2,
        )
        for i in range(n_drones)
    )
    actors = tuple(
        ActorSpec(f"walker{k}", WaypointMotion(((0.0, 2.0 * k, 0.9), (20.0, 2.0 * k, 0.9))))
        for k in range(n_actors)
    )
    volume = FlightVolume((-50.0, -80.0, 0.0), (50.0, 50.0, 20.0))
    return Scenario(
        f"bench_{n_drones}", drones, actors, duration_s=1e6, flight_volume=volume,
    )


def measure(n_drones: int, steps: int, seed: int = 0) -> dict[str, float]:
    """One row of the benchmark."""
    import numpy as np

    from cinema_env.env import CinemaParallelEnv
    from cinema_env.sim import (
        bare_loop_steps_per_s,
        floor_loop_steps_per_s,
        world_loop_steps_per_s,
    )

    scenario = benchmark_scenario(n_drones)
    env = CinemaParallelEnv(scenario)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    resets = []
    for r in range(20):
        start = time.perf_counter()
        env.reset(seed=seed + r)
        resets.append(time.perf_counter() - start)
    actions = rng.normal(0.0, 0.02, size=(steps, n_drones, 6)).astype(np.float32)
    step_s = np.empty(steps)
    cpu_s = 0.0
    for k in range(steps):
        batch = {a: actions[k, i] for i, a in enumerate(env.possible_agents)}
        cpu_start = time.process_time()
        start = time.perf_counter()
        env.step(batch)
        step_s[k] = time.perf_counter() - start
        cpu_s += time.process_time() - cpu_start
        if not env.agents:
            env.reset(seed=seed + k)
    env.close()
    env_rate = steps / float(step_s.sum())
    bare_rate = bare_loop_steps_per_s(scenario, steps)
    floor_rate = floor_loop_steps_per_s(scenario, steps)
    world_rate = world_loop_steps_per_s(scenario, steps)
    return {
        "drones": n_drones,
        "actors": len(scenario.actors),
        "env_steps_per_s": round(env_rate, 1),
        "bare_steps_per_s": round(bare_rate, 1),
        "ratio": round(env_rate / bare_rate, 3),
        "reset_ms": round(1e3 * float(np.median(resets)), 2),
        "env_median_us": round(1e6 * float(np.median(step_s)), 1),
        "env_cpu_us": round(1e6 * cpu_s / steps, 1),
        "floor_steps_per_s": round(floor_rate, 1),
        "floor_ratio": round(floor_rate / bare_rate, 3),
        "world_steps_per_s": round(world_rate, 1),
        "world_ratio": round(world_rate / bare_rate, 3),
    }


_RATES = ("env_steps_per_s", "bare_steps_per_s", "floor_steps_per_s", "world_steps_per_s")
_TIMES = ("env_median_us", "env_cpu_us")


def median_row(runs: list[dict[str, float]]) -> dict[str, float]:
    """One row from repeated `measure` runs of a drone count: the median of every rate, step
    time and of the reset time, the ratios of the median rates."""
    row = dict(runs[0])
    for key in (*_RATES, *_TIMES, "reset_ms"):
        row[key] = round(statistics.median(r[key] for r in runs), 2 if key == "reset_ms" else 1)
    bare = row["bare_steps_per_s"]
    for ratio, rate in (("ratio", "env_steps_per_s"), ("floor_ratio", "floor_steps_per_s"),
                        ("world_ratio", "world_steps_per_s")):
        row[ratio] = round(row[rate] / bare, 3)
    return row


def add_arguments(parser: argparse.ArgumentParser) -> None:
    positive = int_at_least(1)
    parser.add_argument("--drones", type=comma_list(positive, what="an integer >= 1"),
                        default=[1, 2, 4, 8], help="comma-separated drone counts")
    parser.add_argument("--steps", type=positive, default=3000, help="env steps per row")
    parser.add_argument("--repeats", type=positive, default=1,
                        help="runs per row; rates and reset time are their medians")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_progress(parser)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    counts = args.drones
    bar = tqdm(total=len(counts) * args.repeats, desc="bench-env", unit="run",
               disable=not progress_enabled(args))
    results = []
    for n in counts:
        runs = []
        for seed in range(args.repeats):
            runs.append(measure(n, args.steps, seed))
            bar.update()
        results.append(median_row(runs))
    bar.close()
    if args.json:
        print(json.dumps({"results": results}, indent=2))
        return 0
    print(f"{'drones':>6} {'actors':>6} {'env steps/s':>12} {'bare steps/s':>13} "
          f"{'ratio':>6} {'reset ms':>9} {'floor steps/s':>14} {'floor ratio':>12} "
          f"{'world steps/s':>14} {'world ratio':>12} {'env us median':>14} {'env us CPU':>11}")
    for r in results:
        print(f"{r['drones']:>6} {r['actors']:>6} {r['env_steps_per_s']:>12.0f} "
              f"{r['bare_steps_per_s']:>13.0f} {r['ratio']:>6.2f} {r['reset_ms']:>9.2f} "
              f"{r['floor_steps_per_s']:>14.0f} {r['floor_ratio']:>12.2f} "
              f"{r['world_steps_per_s']:>14.0f} {r['world_ratio']:>12.2f} "
              f"{r['env_median_us']:>14.1f} {r['env_cpu_us']:>11.1f}")
    return 0
