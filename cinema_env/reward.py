"""The whole team's reward terms and framing geometry in one compiled call per step.

`team_step_terms` loops over the drones symbolically and calls the shared cost functions
(`cinema_env.costs.stage_cost_terms`), the rail errors and the framing geometry for each, so a
single CasADi evaluation gives the env every drone's cost terms and metrics. Nothing here is a
new formula: it only arranges the shared ones for M drones.
"""

from __future__ import annotations

import casadi as ca

from cinema_env.camera import Intrinsics
from cinema_env.costs import TARGET_SIZE, stage_cost_terms
from cinema_env.metrics import framing_geometry
from cinema_env.model import DEFAULT_PARAMS, PX, PZ, QuadrotorParams
from cinema_env.rails import lag_contour_errors
from cinema_env.symbolic import dual


@dual
def team_step_terms(
    states: ca.SX, actions: ca.SX, theta_dots: ca.SX, subjects: ca.SX, targets: ca.SX,
    rail_points: ca.SX, rail_tangents: ca.SX, weights: ca.SX, betas: ca.SX,
    intrinsics: Intrinsics, params: QuadrotorParams = DEFAULT_PARAMS,
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """Per-drone cost terms and ground-truth framing geometry for M drones and K subjects.

    states (10, M); actions (6, M) normalised; theta_dots (M,) m/s; subjects (3, K) true
    positions; targets (TARGET_SIZE * K, M) each drone's targets_array flattened column-major;
    rail_points, rail_tangents (3, M) at each drone's theta*; weights (WEIGHT_SIZE, M);
    betas (M,).
    Returns terms (6, M) in COST_TERM_NAMES order; subject pixels (2K, M) as [u0, v0, u1, …];
    subject depths (K, M); subject distances (K, M); other-drone pixels (2(M-1), M); other
    depths (M-1, M); rail errors (2, M) as [lag, contour].
    """
    n_drones = states.shape[1]
    n_subjects = subjects.shape[1]
    columns: list[list[ca.SX]] = [[] for _ in range(7)]
    for i in range(n_drones):
        x = states[:, i]
        others = ca.horzcat(*[states[PX : PZ + 1, j] for j in range(n_drones) if j != i])
        if n_drones == 1:
            others = ca.SX(3, 0)
        target = ca.reshape(targets[:, i], TARGET_SIZE, n_subjects)
        terms = stage_cost_terms(
            x, actions[:, i], theta_dots[i], subjects, target, rail_points[:, i],
            rail_tangents[:, i], others, weights[:, i], betas[i], intrinsics, params,
        )
        pixels, depths, distances, other_pixels, other_depths = framing_geometry(
            x, subjects, others, intrinsics
        )
        lag, contour = lag_contour_errors(rail_points[:, i], rail_tangents[:, i], x[PX : PZ + 1])
        columns[0].append(ca.vertcat(*terms))
        columns[1].append(ca.reshape(pixels, 2 * n_subjects, 1))
        columns[2].append(depths)
        columns[3].append(distances)
        columns[4].append(ca.reshape(other_pixels, 2 * (n_drones - 1), 1))
        columns[5].append(other_depths)
        columns[6].append(ca.vertcat(lag, contour))
    return tuple(ca.horzcat(*column) for column in columns)
