"""The env's rewards and infos of one control step, from one compiled evaluation.

`TeamReward` binds `cinema_env.reward.team_step_terms` (compiled CasADi) by input name to the
team's arrays (the World's live states, the clipped actions, the step kernel's theta* rates and
rail frames, the subjects' true positions), writes the shots' constants (targets, weights,
betas) after an edit; `StepInfos`, bound to the same arrays and theta*, turns the outputs into
every drone's infos (the layout is documented in `cinema_env.env`), the occlusion cost
(`occlusion_terms`, `cinema_env.occlusion`) and the zoom included; `take_rewards` gives the
rewards from them.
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

BOUND_INPUTS = (
    "states", "actions", "theta_dots", "subjects", "rail_points", "rail_tangents", "zooms",
    "zoom_actions",
)
"""The evaluator's inputs read in place from the team's arrays (by `team_step_terms`' names);
its others (targets, weights, betas) are the shots' constants, written after an edit."""


class TeamReward:
    """Every drone's cost terms and ground-truth metrics in one compiled evaluation.

    arrays: for each name of `BOUND_INPUTS`, the contiguous float64 array (kept alive and in
    place by the caller) holding that input row by row per drone (per subject for
    ``subjects``): (M, 10), (M, 6), (M,), (K, 3), (M, 3), (M, 3), and the zoom factors and
    clipped zoom actions (M,), (M,) (`cinema_env.zoom.ZoomBank`).
    """

    def __init__(self, n_drones: int, n_subjects: int, intrinsics: Intrinsics,
                 params: QuadrotorParams, arrays: Mapping[str, np.ndarray]) -> None:
        m, k = n_drones, n_subjects
        self._m, self._k = m, k
        self.n_subjects = k
        evaluator = team_step_terms.evaluator(
            np.zeros((STATE_DIM, m)), np.zeros((6, m)), np.zeros(m), np.zeros((3, k)),
            np.zeros((TARGET_SIZE * k, m)), np.zeros((3, m)), np.zeros((3, m)),
            np.zeros((WEIGHT_SIZE, m)), np.zeros(m), np.ones(m), np.zeros(m), intrinsics, params,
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
        self._dropped: np.ndarray | None = None
        """(M, 3, K): True where a shot does not frame a subject in its framing and distance
        error rows (where the subject metrics read 0.0); None where every metric is kept."""

    def evaluate(self, shots: Sequence[ShotState], revision: int) -> dict[str, np.ndarray]:
        """Evaluate on the bound arrays, the shots' constants written first where `revision`
        (`ShotTracker.revision`) changed since the last evaluation; the outputs."""
        if revision != self._revision:
            m, k = self._m, self._k
            targets = np.array([shot.targets for shot in shots])
            self.target_rows = [tuple(map(tuple, t)) for t in targets.tolist()]
            self.framed = targets[:, 3] > 0
            dropped = ~(self.framed.reshape(m, 1, k) | (np.arange(3) == 2)[:, None])
            self._dropped = dropped if dropped.any() else None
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
        metrics = self.outputs["subject_metrics"].copy()
        if self._dropped is not None:
            metrics[self._dropped] = 0.0
        return metrics


def occlusion_terms(occlusion: TeamOcclusion, n_subjects: int, cameras: np.ndarray,
                    subjects: np.ndarray, shots: Sequence[ShotState]
                    ) -> tuple[list[float], np.ndarray] | None:
    """Each drone's occlusion cost (M,) and per subject whether an obstacle cuts its sight
    line (M, K) bool, for cameras (M, 3) and subjects (K, 3) (m, world); None without
    obstacles (nothing to cost or to test)."""
    if not occlusion.rows.shape[0]:
        return None
    costs, occluded = occlusion.evaluate(
        cameras, subjects,
        np.array([shot.targets[3] for shot in shots]),
        np.array([shot.weights.occlusion_per_m2 for shot in shots]),
    )
    return costs.tolist(), occluded


INFO_INPUTS = (
    "subjects", "thetas", "rail_points", "rail_tangents", "theta_dots", "actions", "zooms",
    "zoom_actions",
)
"""The team's arrays `StepInfos` reads in place (the names `TeamReward` binds, and theta*)."""


class StepInfos:
    """Every drone's infos of a step (the layout `cinema_env.env` documents) from a
    `TeamReward`'s outputs and the team's arrays.

    arrays: for each name of `INFO_INPUTS`, the array (kept alive and in place by the caller):
    the subjects' true positions (K, 3), theta* (M,), the rail frames (M, 3) and (M, 3), the
    rates of theta* (M,), the clipped actions (M, 6), the zoom factors and clipped zoom
    actions (M,), (M,) (1.0 and 0.0 for a fixed lens). other_names: row i, the agent names of
    the drones other than i. occlusion: the obstacles' occlusion cost and sight test.
    """

    def __init__(self, reward: TeamReward, arrays: Mapping[str, np.ndarray],
                 other_names: Sequence[Sequence[str]], occlusion: TeamOcclusion) -> None:
        self._reward = reward
        (self._subjects, self._thetas, self._points, self._tangents, self._theta_dots,
         self._actions, self._zooms, self._zoom_actions) = (arrays[n] for n in INFO_INPUTS)
        self._other_names = other_names
        self._occlusion = occlusion

    def build(self, outputs: Mapping[str, np.ndarray], shots: Sequence[ShotState],
              events: Sequence[tuple[CollisionEvent, ...]], left_volume: Sequence[bool],
              states: np.ndarray, velocities: np.ndarray, agents: Sequence[str],
              time_s: float, truncated: bool) -> dict[str, dict[str, Any]]:
        """The infos of `agents` from the reward's `outputs`, the shots and, per drone, its
        collision events and whether it left the flight volume; states (M, 10) and velocities
        (M, 3) are fresh arrays whose rows go into the infos. The subjects' true positions are
        one list shared by every agent's infos; each drone's occlusion cost is added to its
        total (`occlusion_terms`; without obstacles cost 0.0 and no subject occluded)."""
        reward = self._reward
        metrics = reward.kept_metrics()
        framing_errors, distance_errors, subject_distances = (
            metrics[:, 0], metrics[:, 1], metrics[:, 2]
        )
        m = len(agents)
        subjects = self._subjects
        occlusion = occlusion_terms(self._occlusion, reward.n_subjects, states[:, :3], subjects,
                                    shots)
        occluded_costs, occluded = (
            ([0.0] * m, np.zeros((m, reward.n_subjects), dtype=bool)) if occlusion is None
            else occlusion
        )
        add_occlusion = occlusion is not None
        subject_rows = subjects.tolist()
        infos: dict[str, dict[str, Any]] = {}
        # Rows of the (M, ...) arrays, one per drone, all of the same length (no strict zip).
        for (
            agent, costs, hits, left, state, velocity, framing_error, visible, distance_error,
            distance, (lag, contour), theta, shot, names, view, point, tangent, theta_dot,
            action, target, framed, occlusion_cost, blocked, factor, zoom_action,
        ) in zip(
            agents, starmap(cost_terms_dict, outputs["terms"].tolist()), events, left_volume,
            states, velocities, framing_errors, outputs["in_frame"] != 0, distance_errors,
            subject_distances, outputs["rail_errors"].tolist(), self._thetas.tolist(), shots,
            self._other_names, outputs["in_view"].tolist(), self._points.tolist(),
            self._tangents.tolist(), self._theta_dots.tolist(), self._actions.tolist(),
            reward.target_rows, reward.framed.copy(), occluded_costs, occluded,
            self._zooms.tolist(), self._zoom_actions.tolist(), strict=False,
        ):
            costs["occlusion"] = occlusion_cost
            if add_occlusion:
                costs["total"] += occlusion_cost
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
                    "subject_occluded": blocked,
                },
                "collisions": hits,
                "left_volume": left,
                "true_state": state,
                "true_velocity": velocity,
                "time_s": time_s,
                "TimeLimit.truncated": truncated,
                "truth": {
                    "subjects_m": subject_rows,
                    "rail_point_m": point,
                    "rail_tangent": tangent,
                    "theta_dot_m_s": theta_dot,
                    "targets": target,
                    "weights": shot.weights,
                    "beta": shot.beta,
                    "action": action,
                    "zoom_action": zoom_action,
                },
                "zoom": factor,
            }
        return infos


def take_rewards(
    infos: Mapping[str, Mapping[str, Any]], ended_early: bool, steps_left: int,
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
