"""The env's rewards and infos of one control step, from one compiled evaluation.

`TeamReward` binds `cinema_env.reward.team_step_terms` (compiled CasADi) by input name to the
team's arrays (the World's live states, the clipped actions, the step kernel's theta* rates and
rail frames, the subjects' true positions), writes the shots' constants (targets, weights,
betas) after an edit, and turns the outputs into every drone's infos (the layout is
documented in `cinema_env.env`), the occlusion cost (`cinema_env.occlusion`) included;
`take_rewards` gives the rewards from them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import compress, starmap
from typing import Any

import numpy as np

from cinema_env.camera import Intrinsics
from cinema_env.costs import TARGET_SIZE, WEIGHT_SIZE, cost_terms_dict
from cinema_env.model import STATE_DIM, QuadrotorParams
from cinema_env.occlusion import TeamOcclusion
from cinema_env.reward import team_step_terms
from cinema_env.shot_tracker import ShotState
from cinema_env.sim.contacts import CollisionEvent

BOUND_INPUTS = ("states", "actions", "theta_dots", "subjects", "rail_points", "rail_tangents")
"""The evaluator's inputs read in place from the team's arrays (by `team_step_terms`' names);
its others (targets, weights, betas) are the shots' constants, written after an edit."""


class TeamReward:
    """Every drone's cost terms and ground-truth metrics in one compiled evaluation.

    arrays: for each name of `BOUND_INPUTS`, the contiguous float64 array (kept alive and in
    place by the caller) holding that input row by row per drone (per subject for
    ``subjects``): (M, 10), (M, 6), (M,), (K, 3), (M, 3), (M, 3).
    """

    def __init__(self, n_drones: int, n_subjects: int, intrinsics: Intrinsics,
                 params: QuadrotorParams, arrays: Mapping[str, np.ndarray]) -> None:
        m, k = n_drones, n_subjects
        self._m, self._k = m, k
        evaluator = team_step_terms.evaluator(
            np.zeros((STATE_DIM, m)), np.zeros((6, m)), np.zeros(m), np.zeros((3, k)),
            np.zeros((TARGET_SIZE * k, m)), np.zeros((3, m)), np.zeros((3, m)),
            np.zeros((WEIGHT_SIZE, m)), np.zeros(m), intrinsics, params,
        )
        for name in BOUND_INPUTS:
            evaluator.bind(name, arrays[name])
        self._evaluator = evaluator
        # Outputs are (rows, M) column-major, so drone i's column is row i of an (M, rows);
        # the subject metrics' column is three rows of K.
        self.outputs = {
            name: evaluator.output(name).reshape(m, 3, k) if name == "subject_metrics"
            else evaluator.output(name).reshape(m, -1) if evaluator.output(name).size
            else evaluator.output(name).reshape(m, 0)
            for name in evaluator.function.name_out()
        }
        """The outputs by name, as (M, ...) views overwritten by every evaluation."""
        self._revision: int | None = None
        self.target_rows: list[tuple[tuple[float, ...], ...]] = []
        """Per drone, its shot's `targets_array` (TARGET_SIZE, K) as nested tuples: the
        infos' truth entry (immutable, so shared by every step's infos without a copy)."""
        self.framed = np.zeros((m, k), dtype=bool)
        """(M, K): the subjects each shot frames (a positive image weight)."""
        self._kept = np.zeros((m, 3, k), dtype=bool)
        """(M, 3, K): False where a shot does not frame a subject in its framing and distance
        error rows, True elsewhere (where the subject metrics are kept)."""

    def evaluate(self, shots: Sequence[ShotState], revision: int) -> dict[str, np.ndarray]:
        """Evaluate on the bound arrays, the shots' constants written first where `revision`
        (`ShotTracker.revision`) changed since the last evaluation; the outputs."""
        if revision != self._revision:
            m, k = self._m, self._k
            targets = np.array([shot.targets for shot in shots])
            self.target_rows = [tuple(map(tuple, t)) for t in targets.tolist()]
            self.framed = targets[:, 3] > 0
            self._kept = self.framed.reshape(m, 1, k) | (np.arange(3) == 2)[:, None]
            evaluator = self._evaluator
            evaluator.input("targets")[:] = np.concatenate(
                [shot.targets.ravel(order="F") for shot in shots]
            )
            evaluator.input("weights")[:] = np.concatenate(
                [shot.weights_vector for shot in shots]
            )
            evaluator.input("betas")[:] = [shot.beta for shot in shots]
            self._revision = revision
        self._evaluator.evaluate()
        return self.outputs

    def kept_metrics(self) -> np.ndarray:
        """The subject metrics (M, 3, K), a fresh array: 0.0 where a shot does not frame a
        subject (framing and distance errors), the evaluation's numbers elsewhere."""
        return np.where(self._kept, self.outputs["subject_metrics"], 0.0)


def add_occlusion(occlusion: TeamOcclusion, agents: Sequence[str], n_subjects: int,
                  cameras: np.ndarray, subjects: np.ndarray, shots: Sequence[ShotState],
                  infos: dict[str, dict[str, Any]]) -> None:
    """Each drone's occlusion cost (`costs["occlusion"]`, in its total) and per subject
    whether an obstacle cuts its sight line (`metrics["subject_occluded"]`), for cameras
    (M, 3) and subjects (K, 3) (m, world)."""
    if not occlusion.rows.shape[0]:  # no obstacle: nothing to cost or to test
        for agent in agents:
            infos[agent]["costs"]["occlusion"] = 0.0
            infos[agent]["metrics"]["subject_occluded"] = np.zeros(n_subjects, dtype=bool)
        return
    costs, occluded = occlusion.evaluate(
        cameras, subjects,
        np.array([shot.targets[3] for shot in shots]),
        np.array([shot.weights.occlusion_per_m2 for shot in shots]),
    )
    for agent, cost, blocked in zip(agents, costs.tolist(), occluded, strict=True):
        terms = infos[agent]["costs"]
        terms["occlusion"] = cost
        terms["total"] += cost
        infos[agent]["metrics"]["subject_occluded"] = blocked


def step_infos(
    reward: TeamReward, outputs: Mapping[str, np.ndarray], *, agents: Sequence[str],
    other_names: Sequence[Sequence[str]], shots: Sequence[ShotState],
    events: Sequence[tuple[CollisionEvent, ...]], left_volume: Sequence[bool],
    states: np.ndarray, velocities: np.ndarray, subjects: list[list[float]],
    progress: Sequence[float], points: np.ndarray, tangents: np.ndarray,
    theta_dots: np.ndarray, actions: np.ndarray, time_s: float, truncated: bool,
) -> dict[str, dict[str, Any]]:
    """Every drone's infos (without occlusion: `add_occlusion`) from `outputs`.

    states (M, 10) and velocities (M, 3) are fresh arrays whose rows go into the infos;
    subjects the subjects' true positions as one list shared by every agent's infos.
    """
    metrics = reward.kept_metrics()
    framing_errors, distance_errors, subject_distances = (
        metrics[:, 0], metrics[:, 1], metrics[:, 2]
    )
    infos: dict[str, dict[str, Any]] = {}
    # Rows of the (M, ...) arrays, one per drone, all of the same length (no strict zip).
    for (
        agent, costs, hits, left, state, velocity, framing_error, visible, distance_error,
        distance, (lag, contour), theta, shot, names, view, point, tangent, theta_dot,
        action, target, framed,
    ) in zip(
        agents, starmap(cost_terms_dict, outputs["terms"].tolist()), events, left_volume,
        states, velocities, framing_errors, outputs["in_frame"] != 0, distance_errors,
        subject_distances, outputs["rail_errors"].tolist(), progress, shots, other_names,
        outputs["in_view"].tolist(), points.tolist(), tangents.tolist(), theta_dots.tolist(),
        actions.tolist(), reward.target_rows, reward.framed.copy(),
        strict=False,
    ):
        infos[agent] = {
            "progress_m": theta,
            "costs": costs,
            "metrics": {
                "framed": framed,
                "framing_error_px": framing_error,
                "in_frame": visible,
                "distance_error_m": distance_error,
                "subject_distances_m": distance,
                "contour_error_m": contour,
                "lag_error_m": lag,
                "rail_length_m": shot.rail.length,
                "drones_in_view": list(compress(names, view)),
            },
            "collisions": hits,
            "left_volume": left,
            "true_state": state,
            "true_velocity": velocity,
            "time_s": time_s,
            "TimeLimit.truncated": truncated,
            "truth": {
                "subjects_m": subjects,
                "rail_point_m": point,
                "rail_tangent": tangent,
                "theta_dot_m_s": theta_dot,
                "targets": target,
                "weights": shot.weights,
                "beta": shot.beta,
                "action": action,
            },
        }
    return infos


def take_rewards(
    infos: Mapping[str, Mapping[str, Any]], *, ended_early: bool, steps_left: int,
    collision_penalty: float, step_cost_bound: float,
) -> dict[str, float]:
    """Every drone's reward: minus its step cost (``costs["total"]``) clipped at
    `step_cost_bound` B, minus `collision_penalty` where it collided or left the flight volume,
    minus B times `steps_left` (the control steps the take loses) for every drone when the take
    ended early. Flying on costs at most B a step, so an early end never pays."""
    lost = step_cost_bound * steps_left if ended_early else 0.0
    return {
        agent: -min(info["costs"]["total"], step_cost_bound) - lost
        - (collision_penalty if info["collisions"] or info["left_volume"] else 0.0)
        for agent, info in infos.items()
    }
