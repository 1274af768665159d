"""Fly a policy on the ParallelEnv and score it on the env's true reward and metrics.

`evaluate_policy_on` runs one episode per seed of any `controllers.base.Policy` (MPCC,
heuristic, learned) and returns an `EpisodeResult` each; `summarize` reduces them to means and
standard deviations over episodes. Returns are sums of the env's rewards (the negated paper cost
minus penalties); errors are in pixels (framing) and metres (distance, contour).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cinema_env.env import CinemaParallelEnv
from cinema_env.procedural import expand_names
from cinema_env.scene import Scenario
from controllers.base import Policy


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluation episode, on the env's true reward and ground-truth metrics.

    returns: per drone, the sum of the env's rewards. Means are over steps, drones and framed
    subjects (NaN where a drone frames nobody).
    """

    seed: int
    returns: dict[str, float]
    steps: int
    terminated: bool
    """The take was cut by a collision or by leaving the flight volume."""
    mean_framing_error_px: float
    in_frame_fraction: float
    mean_abs_distance_error_m: float
    mean_abs_contour_error_m: float
    progress_fraction: dict[str, float] = field(default_factory=dict)
    """Final theta* over the rail length, per drone."""

    @property
    def team_return(self) -> float:
        """The sum of every drone's return."""
        return float(sum(self.returns.values()))


def evaluate_policy_on(
    scenario: str | Path | Scenario, policy: Policy, seeds: Sequence[int]
) -> list[EpisodeResult]:
    """Fly `policy` for one episode per seed on the ParallelEnv; the env's return and metrics.

    The loop any benchmark runs: ``policy.reset(seed); obs = env.reset(seed); while env.agents:
    obs = env.step(policy.act(obs))``.
    """
    env = CinemaParallelEnv(scenario)
    results = []
    try:
        for seed in seeds:
            policy.reset(seed)
            observations, _ = env.reset(seed=seed)
            returns = dict.fromkeys(env.possible_agents, 0.0)
            framing, in_frame, distance, contour = [], [], [], []
            steps, terminated, progress = 0, False, {}
            while env.agents:
                observations, rewards, terminations, _, infos = env.step(policy.act(observations))
                steps += 1
                for agent, reward in rewards.items():
                    returns[agent] += reward
                    metrics = infos[agent]["metrics"]
                    framed = metrics["framed"]
                    framing.extend(metrics["framing_error_px"][framed])
                    in_frame.extend(metrics["in_frame"][framed])
                    distance.extend(np.abs(metrics["distance_error_m"][framed]))
                    contour.append(abs(metrics["contour_error_m"]))
                    progress[agent] = infos[agent]["progress_m"] / metrics["rail_length_m"]
                terminated = any(terminations.values())
            results.append(
                EpisodeResult(
                    seed=int(seed), returns=returns, steps=steps, terminated=terminated,
                    mean_framing_error_px=_mean(framing), in_frame_fraction=_mean(in_frame),
                    mean_abs_distance_error_m=_mean(distance),
                    mean_abs_contour_error_m=_mean(contour), progress_fraction=progress,
                )
            )
    finally:
        env.close()
    return results


def evaluate_on_shots(scenario: str, policy: Policy, episodes: int) -> list[EpisodeResult]:
    """`evaluate_policy_on` on the first `episodes` held-out seeds of `scenario`, or, where it
    names several shots (`cinema_env.procedural.expand_names`), the first held-out seed of
    each of them (one episode per shot)."""
    from controllers.vec_adapter import held_out_seeds

    shots = expand_names(scenario)
    if len(shots) == 1:
        return evaluate_policy_on(shots[0], policy, held_out_seeds(episodes))
    return [r for shot in shots for r in evaluate_policy_on(shot, policy, held_out_seeds(1))]


def summarize(results: Sequence[EpisodeResult]) -> dict[str, float]:
    """Mean and std (over episodes) of the team return, and the mean metrics."""
    returns = np.array([r.team_return for r in results])
    return {
        "episodes": len(results),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "framing_error_px": _mean([r.mean_framing_error_px for r in results]),
        "in_frame_fraction": _mean([r.in_frame_fraction for r in results]),
        "abs_distance_error_m": _mean([r.mean_abs_distance_error_m for r in results]),
        "abs_contour_error_m": _mean([r.mean_abs_contour_error_m for r in results]),
        "terminated_fraction": float(np.mean([r.terminated for r in results])),
    }



def _mean(values: Sequence[float] | np.ndarray) -> float:
    return float(np.mean(values)) if len(values) else math.nan
