"""The benchmark suite: policies x scenarios x seeds, run locally or on Ray, same results.

`run_episode` is the unit of work: a pure function of (scenario, policy, seed) apart from the
wall-clock timing metrics (`scenarios.metrics.TIMING_METRICS`), so the local process pool and
Ray give identical records for the same seeds. `run_suite` fans the units out and collects the
records in a fixed order.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any, Literal

import numpy as np
from tqdm import tqdm

from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import Box, Cylinder, Scenario, primitive_obstacles
from cinema_env.shotfile import load
from scenarios.metrics import EpisodeRecorder
from scenarios.policies import make_policy

Executor = Literal["local", "ray"]


@dataclass(frozen=True)
class EpisodeSpec:
    """One unit of work: a scenario (library name or path), a policy name and a seed."""

    scenario: str
    policy: str
    seed: int
    max_steps: int | None = None
    masks: bool = False
    trusted: bool = False
    pose_noise: tuple[float, float] | None = None
    """The drones' pose noise (position std m, attitude std rad) replacing the shot's."""
    solve_budget_s: float | None = None
    """The MPCC's solve-time budget per control step (s): None its default (the control
    period less 20 %), ``math.inf`` none, so that on a loaded machine every metric is a
    function of the seed (no "deadline" fallback changes the flight)."""


def with_pose_noise(scenario: Scenario, position_std_m: float, attitude_std_rad: float
                    ) -> Scenario:
    """`scenario` with its drones' poses measured with these standard deviations (m, rad)."""
    noise = dataclasses.replace(scenario.sensor_noise, drone_position_std_m=position_std_m,
                                drone_attitude_std_rad=attitude_std_rad)
    return dataclasses.replace(scenario, sensor_noise=noise)


def _masks_in_view(
    env: CinemaParallelEnv, renderer: Any
) -> tuple[dict[str, bool], dict[str, list[bool]]]:
    """Per agent, from its onboard segmentation mask: does any pixel of another drone's body
    show, and, per subject, does any pixel of that actor's body show?"""
    states = env.world.drone_states()
    drone_ids = env.world.drone_body_ids
    actor_ids = env.world.actor_body_ids
    seen, subjects = {}, {}
    for i, agent in enumerate(env.possible_agents):
        segmentation = renderer.onboard(states, i, float(env.zoom_factors[i])).segmentation
        others = [uid for j, uid in enumerate(drone_ids) if j != i]
        seen[agent] = bool(np.isin(segmentation, others).any())
        subjects[agent] = [bool(np.any(segmentation == uid)) for uid in actor_ids]
    return seen, subjects


def run_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """Fly one episode and return its record: per-drone metrics, trajectories, rails."""
    scenario = load(spec.scenario)
    if spec.pose_noise is not None:
        scenario = with_pose_noise(scenario, *spec.pose_noise)
    env = CinemaParallelEnv(scenario)
    policy = make_policy(
        spec.policy, scenario, spec.seed, trusted=spec.trusted, solve_budget_s=spec.solve_budget_s
    )
    observations, _ = env.reset(seed=spec.seed)
    policy.reset(spec.seed)
    recorder = EpisodeRecorder(env.possible_agents, env.control_dt_s)
    renderer = None
    if spec.masks:
        from cinema_env.render import Renderer

        renderer = Renderer(env.world, env.intrinsics, 160)
    terminated = truncated = False
    started = time.perf_counter()
    while env.agents and (spec.max_steps is None or recorder.steps < spec.max_steps):
        t0 = time.perf_counter()
        actions = policy.act(observations)
        t1 = time.perf_counter()
        observations, rewards, terminations, truncations, infos = env.step(actions)
        t2 = time.perf_counter()
        masks, subjects_seen = (
            _masks_in_view(env, renderer) if renderer is not None else (None, None)
        )
        recorder.record(
            actions, rewards, infos, t1 - t0, t2 - t1, getattr(policy, "last_stats", None), masks,
            subjects_seen,
        )
        terminated = any(terminations.values())
        truncated = any(truncations.values())
    recorder.finish(terminated, truncated)
    env.close()
    return {
        "scenario": scenario.name,
        "policy": spec.policy,
        "seed": spec.seed,
        "drones": recorder.summary(),
        "team": team_metrics(recorder.summary()),
        "trajectories": recorder.trajectories(),
        "rails": [[list(p) for p in d.shot.rail_points] for d in scenario.drones],
        "obstacles": _footprints(scenario),
        "wall_time_s": time.perf_counter() - started,
    }


def team_metrics(per_drone: dict[str, dict[str, float]]) -> dict[str, float]:
    """One number per metric for the team: minima for separations, sums for counts, means
    (over drones) for the rest."""
    names = sorted({name for metrics in per_drone.values() for name in metrics})
    team = {}
    for name in names:
        values = np.array([m.get(name, np.nan) for m in per_drone.values()], float)
        if name.startswith("min_"):
            team[name] = float(np.nanmin(values)) if np.isfinite(values).any() else float("nan")
        elif name.startswith(("collisions", "fallbacks", "alarms")):
            team[name] = float(np.sum(values))
        elif name in ("steps", "terminated", "truncated"):
            team[name] = float(values[0])
        else:
            team[name] = float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")
    return team


def _footprints(scenario: Scenario) -> list[dict[str, Any]]:
    shapes: list[dict[str, Any]] = []
    for obstacle in primitive_obstacles(scenario.obstacles):
        if isinstance(obstacle, Box):
            shapes.append({"box": [*obstacle.center[:2], *obstacle.half_extents[:2],
                                   obstacle.yaw_rad]})
        elif isinstance(obstacle, Cylinder):
            shapes.append({"cylinder": [*obstacle.base_center[:2], obstacle.radius_m]})
    return shapes


def episode_specs(
    scenarios: Sequence[str], policies: Sequence[str], seeds: Iterable[int], **options: Any
) -> list[EpisodeSpec]:
    """Every (scenario, policy, seed) combination, in a fixed order."""
    seeds = list(seeds)
    return [
        EpisodeSpec(s, p, seed, **options) for s in scenarios for p in policies for seed in seeds
    ]


def run_suite(
    specs: Sequence[EpisodeSpec],
    executor: Executor = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every episode and return the records in the order of `specs`."""
    runner: Callable[..., list[dict[str, Any]]]
    runner = _run_ray if executor == "ray" else _run_local
    if executor not in ("local", "ray"):
        raise ValueError(f"executor must be 'local' or 'ray', got {executor!r}")
    return runner(specs, workers or os.cpu_count() or 1, ray_address, progress)


def _run_local(
    specs: Sequence[EpisodeSpec], workers: int, _address: str | None, progress: bool
) -> list[dict[str, Any]]:
    results: list[dict[str, Any] | None] = [None] * len(specs)
    bar = tqdm(total=len(specs), desc="episodes", unit="ep", disable=not progress)
    if workers == 1:
        for i, spec in enumerate(specs):
            results[i] = run_episode(spec)
            bar.update()
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_episode, spec): i for i, spec in enumerate(specs)}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                bar.update()
    bar.close()
    return [r for r in results if r is not None]


def _run_ray(
    specs: Sequence[EpisodeSpec], workers: int, address: str | None, progress: bool
) -> list[dict[str, Any]]:
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(run_episode)
        pending = {remote.remote(spec): i for i, spec in enumerate(specs)}
        results: list[dict[str, Any] | None] = [None] * len(specs)
        bar = tqdm(total=len(specs), desc="episodes (ray)", unit="ep", disable=not progress)
        waiting = list(pending)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                results[pending[ref]] = ray.get(ref)
                bar.update()
        bar.close()
        return [r for r in results if r is not None]
    finally:
        if started_here:
            ray.shutdown()
