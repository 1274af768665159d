"""What one MPCC drone carries from step to step, and the warm start built from it.

The previous solution is moved forward by one control period (`shifted_plan`; the planning step
``dt_s`` is at least that long, so stages are interpolated) and serves as the next initial
guess (`warm_start_guess`) with its multipliers. Theta (m of arc length along the rail) is the
drone's own state: `resynced_theta` keeps the plan's theta unless the rail changed or theta
drifted too far from the observation's theta*, and always clips it into the observation's rail
window ``[centre - half width, centre + half width]`` within ``[0, rail length]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cinema_env.model import QuadrotorParams
from cinema_env.rails import local_rail
from controllers.base import FAULT_REASONS
from controllers.mpcc_problem import THETA, MPCCProblem, augmented_step

NLP_SLACK_FLOOR = 0.1
"""Interior-point NLP solvers (fatrop especially) fail often from slacks exactly at their
bound: their warm-start slacks are raised to at least this."""
RAIL_CHANGE_M = 0.05
"""A rail vector whose curve moved more than this at the drone's theta is a new rail (m);
re-fits of the same rail in a shifted window agree far better."""


@dataclass
class DroneMemory:
    """What one drone carries from step to step."""

    plan: np.ndarray | None = None
    """Latest plan w, shifted to the current step (None: no usable plan)."""
    lam_w: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    plan_age: int = 0
    """Control steps since the plan was solved."""
    rail: np.ndarray | None = None
    """The rail vector the plan was solved with (`cinema_env.rails.local_parameters`: window
    centre, half width and rail length in m, then the polynomial coefficients)."""
    fail_next: int = 0
    """Injected failures still to come."""
    counts: dict[str, int] = field(
        default_factory=lambda: {"none": 0, "shifted": 0, "hover": 0}
    )
    reasons: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FAULT_REASONS, 0))
    """Fallbacks by `FaultReason`."""


def shifted_plan(problem: MPCCProblem, w: np.ndarray, fraction: float, dt_s: float,
                 params: QuadrotorParams) -> np.ndarray:
    """The plan `w` moved forward by `fraction` of a planning step (control period / `dt_s`):
    stages interpolated at k + fraction, the stage after the last one simulated for `dt_s`
    seconds with the last input held (a zooming drone's zoom at its rate)."""
    z, v = w[problem.state_index], w[problem.input_index]
    z_ext = np.vstack([z, augmented_step(z[-1], v[-1], dt_s, params, problem.config.zoom)])
    v_ext = np.vstack([v, v[-1]])
    shifted = np.empty_like(w)
    shifted[problem.state_index] = (1 - fraction) * z_ext[:-1] + fraction * z_ext[1:]
    shifted[problem.input_index] = (1 - fraction) * v_ext[:-1] + fraction * v_ext[1:]
    return shifted


def resynced_theta(memory: DroneMemory, problem: MPCCProblem, rail: np.ndarray,
                   theta_star: float, resync_distance_m: float) -> float:
    """The drone's own theta (m) at this step: the shifted plan's first theta while the rail is
    the same and it is within `resync_distance_m` of `theta_star`, else `theta_star`; clipped
    into the rail window of `rail`."""
    theta = theta_star
    if memory.plan is not None and memory.rail is not None:
        planned = float(memory.plan[problem.state_index[0, THETA]])
        same_rail = np.array_equal(rail, memory.rail) or _same_curve(memory.rail, rail, planned)
        if same_rail and abs(planned - theta_star) <= resync_distance_m:
            theta = planned
    lo, hi = max(0.0, rail[0] - rail[1]), min(rail[2], rail[0] + rail[1])
    return float(min(max(theta, lo), hi))


def _same_curve(old: np.ndarray, new: np.ndarray, theta: float) -> bool:
    """Whether two rail vectors describe the same rail at `theta` (m): the same length and
    points within RAIL_CHANGE_M of each other there (a re-fit in a moved window)."""
    if abs(new[2] - old[2]) >= 1e-6:
        return False
    old_point, _ = local_rail(old, theta)
    new_point, _ = local_rail(new, theta)
    return bool(np.linalg.norm(old_point - new_point) < RAIL_CHANGE_M)


def warm_start_guess(memory: DroneMemory, problem: MPCCProblem, x0: np.ndarray, theta0: float,
                     slack_floor: float, zoom0: float = 1.0) -> np.ndarray:
    """The shifted plan with its first state replaced by the measurement `x0` and `theta0`
    (and a zooming drone's zoom factor `zoom0`; the theta trajectory moved by the
    re-synchronisation), or a cold guess holding that state at every stage with zero inputs;
    every slack raised to at least `slack_floor`."""
    z0 = np.append(x0, [theta0, zoom0][: problem.config.nz - len(x0)])
    if memory.plan is None:
        guess = np.zeros(problem.n_w)
        guess[problem.state_index] = z0
    else:
        guess = memory.plan.copy()
        thetas = problem.state_index[:, THETA]
        guess[thetas] += theta0 - guess[thetas[0]]
        guess[problem.state_index[0]] = z0
    slack_index = problem.input_index[:, problem.config.n_controls:]
    guess[slack_index] = np.maximum(guess[slack_index], slack_floor)
    return guess
