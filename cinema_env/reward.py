"""The whole team's reward terms and framing geometry in one compiled call per step.

`team_step_terms` loops over the drones symbolically and calls the shared cost functions
(`cinema_env.costs.stage_cost_terms`), the rail errors and the framing geometry for each, so a
single CasADi evaluation gives the env every drone's cost terms and metrics. Nothing here is a
new formula: it only arranges the shared ones for M drones.
"""

from __future__ import annotations

import math

import casadi as ca

from cinema_env.camera import Intrinsics
from cinema_env.costs import OTHER_ROWS, TARGET_SIZE, other_row, stage_cost_terms
from cinema_env.metrics import framing_geometry
from cinema_env.model import DEFAULT_PARAMS, PX, PZ, QuadrotorParams
from cinema_env.rails import lag_contour_errors
from cinema_env.symbolic import dual

TEAM_STEP_OUTPUTS = ("terms", "subject_metrics", "in_frame", "in_view", "rail_errors")
"""The names of `team_step_terms`' outputs, in order."""


@dual(outputs=TEAM_STEP_OUTPUTS)
def team_step_terms(
    states: ca.SX, actions: ca.SX, theta_dots: ca.SX, subjects: ca.SX, targets: ca.SX,
    rail_points: ca.SX, rail_tangents: ca.SX, weights: ca.SX, betas: ca.SX,
    intrinsics: Intrinsics, params: QuadrotorParams = DEFAULT_PARAMS,
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """Per-drone cost terms and ground-truth framing geometry for M drones and K subjects.

    states (10, M); actions (6, M) normalised; theta_dots (M,) m/s; subjects (3, K) true
    positions; targets (TARGET_SIZE * K, M) each drone's targets_array flattened column-major;
    rail_points, rail_tangents (3, M) at each drone's theta*; weights (WEIGHT_SIZE, M);
    betas (M,).
    Returns terms (6, M) in COST_TERM_NAMES order; subject metrics (3K, M): the framing
    errors (K) in px (NaN behind the camera), the distance errors (K) (distance minus target,
    m) and the distances (K) in m; subjects in frame (K, M) as 0/1; other drones in the
    image (M-1, M) as 0/1 (any part of the bounding sphere); rail errors (2, M) as [lag, contour].
    """
    n_drones = states.shape[1]
    n_subjects = subjects.shape[1]
    columns: list[list[ca.SX]] = [[] for _ in range(5)]
    for i in range(n_drones):
        x = states[:, i]
        others = ca.horzcat(*[other_row(states[:, j]) for j in range(n_drones) if j != i])
        if n_drones == 1:
            others = ca.SX(OTHER_ROWS, 0)
        target = ca.reshape(targets[:, i], TARGET_SIZE, n_subjects)
        terms = stage_cost_terms(
            x, actions[:, i], theta_dots[i], subjects, target, rail_points[:, i],
            rail_tangents[:, i], others, weights[:, i], betas[i], intrinsics, params,
        )
        pixels, depths, distances, in_view = framing_geometry(
            x, subjects, others[0:3, :], intrinsics, params.bounding_radius_m
        )
        lag, contour = lag_contour_errors(rail_points[:, i], rail_tangents[:, i], x[PX : PZ + 1])
        errors = [
            ca.if_else(depths[k] > 0, ca.norm_2(pixels[:, k] - target[0:2, k]), math.nan)
            for k in range(n_subjects)
        ]
        in_frame = [_in_image(pixels[:, k], depths[k], intrinsics) for k in range(n_subjects)]
        columns[0].append(ca.vertcat(*terms))
        columns[1].append(ca.vertcat(*errors, distances - target[2, :].T, distances))
        columns[2].append(ca.vertcat(*in_frame) if in_frame else ca.SX(0, 1))
        columns[3].append(in_view)
        columns[4].append(ca.vertcat(lag, contour))
    stacked = [ca.horzcat(*column) for column in columns]
    return stacked[0], stacked[1], stacked[2], stacked[3], stacked[4]


def _in_image(pixel: ca.SX, depth: ca.SX, intrinsics: Intrinsics) -> ca.SX:
    """1 when a projected point is in front of the camera and inside the image, else 0."""
    inside = ca.logic_and(
        ca.logic_and(depth > 0, ca.logic_and(pixel[0] >= 0, pixel[0] < intrinsics.width_px)),
        ca.logic_and(pixel[1] >= 0, pixel[1] < intrinsics.height_px),
    )
    return ca.if_else(inside, 1, 0)
