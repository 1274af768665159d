"""Static obstacles in the MPCC: keep-out rows with slack, and the slots filled every step.

Each protected state of the plan (`controllers.mpcc_problem`) gets one row per obstacle slot,

    (d(p) - r_clear) / OBSTACLE_SLACK_SCALE_M + zeta_k >= 0,

with d the exact signed distance of the drone's position p to the slot's box or cylinder
(`cinema_env.obstacles.signed_distance`, m, world ENU), r_clear the drone's bounding radius
plus OBSTACLE_MARGIN_M, and zeta_k the stage's one slack that the ellipsoids of eq. 9 share:
the same exact L1 + quadratic penalty, so a rail through a pillar is left where needed and an
infeasible start is left at a price, never a failed solve. The RTI linearises d at every step.

`ObstacleSlots` fills a fixed number of slots per drone every control step with the scene's
obstacles nearest to the drone's latest plan (keep-out) and nearest to its sight lines to the
framed subjects (occlusion), as parameters: the solver is built once per slot count, and
the occlusion cost's planning spread per stage (`cinema_env.occlusion.occlusion_residuals`):
OCCLUSION_SPREAD_M_S times the stage's look-ahead time, a planning margin (m, at the subject;
at the sight point its share along the segment) for the error a constant-velocity prediction
of a subject that turns or stops may have grown to by then.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cinema_env.model import QuadrotorParams
from cinema_env.obstacles import (
    FAR_OBSTACLE,
    OBSTACLE_SIZE,
    nearest_slots,
    obstacle_rows,
    signed_distance,
    signed_distances,
)
from cinema_env.scene import Obstacle

OBSTACLE_MARGIN_M = 0.2
"""Clearance kept between the drone's bounding sphere and an obstacle's surface (m)."""
OBSTACLE_SLACK_SCALE_M = 0.5
"""Metres of clearance per unit of slack: a slack of 0.3 is 0.15 m short of the clearance,
about what it means inside a drone-drone ellipsoid."""
DEFAULT_OBSTACLE_SLOTS = 4
DEFAULT_OCCLUDER_SLOTS = 3
OCCLUSION_SPREAD_M_S = 0.5
"""Growth of the planning spread per second of look-ahead (m/s): how fast the error of the
subjects' constant-velocity prediction is assumed to grow."""
_SIGHT_FRACTIONS = np.linspace(0.05, 0.9, 8)[None, None, :, None]
"""Where on each sight segment (fractions of camera to subject) occluders are ranked."""


def clearance_m(params: QuadrotorParams) -> float:
    """r_clear (m): the drone's bounding radius plus OBSTACLE_MARGIN_M."""
    return params.bounding_radius_m + OBSTACLE_MARGIN_M


def keep_out_rows(position: ca.SX, rows: ca.SX, slack: ca.SX, params: QuadrotorParams
                  ) -> ca.SX:
    """(S,) constraint values >= 0 for a position (3,) and slot rows (OBSTACLE_SIZE, S)."""
    clearance = clearance_m(params)
    values = [
        (signed_distance(position, rows[:, j]) - clearance) / OBSTACLE_SLACK_SCALE_M + slack
        for j in range(rows.shape[1])
    ]
    return ca.vertcat(*values) if values else ca.SX(0, 1)


class ObstacleSlots:
    """The keep-out and occluder slot rows of one scene's obstacles for any drone.

    `n_obstacles` and `n_occluders` slots (at most the scene's primitive count); an obstacle
    enters a keep-out slot when the plan comes within `reach_m` of it (m, default: what the
    drone can fly in one horizon, plus the clearance); `spread_m_s` (m/s, >= 0) the occlusion
    margin's planning spread per second of look-ahead.
    """

    def __init__(self, obstacles: tuple[Obstacle, ...], params: QuadrotorParams,
                 horizon_s: float, n_obstacles: int = DEFAULT_OBSTACLE_SLOTS,
                 n_occluders: int = DEFAULT_OCCLUDER_SLOTS, reach_m: float | None = None,
                 spread_m_s: float = OCCLUSION_SPREAD_M_S) -> None:
        if not spread_m_s >= 0:
            raise ValueError(f"spread_m_s must be >= 0 m/s, got {spread_m_s!r}")
        self.spread_m_s = float(spread_m_s)
        self.rows = obstacle_rows(obstacles)
        count = self.rows.shape[0]
        self.n_obstacles, self.n_occluders = min(n_obstacles, count), min(n_occluders, count)
        self.reach_m = (
            clearance_m(params) + params.max_horizontal_speed_m_s * horizon_s
            if reach_m is None else reach_m
        )

    def keep_out(self, positions: np.ndarray) -> np.ndarray:
        """(n_obstacles, OBSTACLE_SIZE): the obstacles nearest to the planned positions (n, 3)."""
        if self.n_obstacles == 0:
            return np.zeros((0, OBSTACLE_SIZE))
        distances = signed_distances(positions, self.rows)
        return nearest_slots(distances, self.rows, self.n_obstacles, self.reach_m)

    def occluders(self, cameras: np.ndarray, subjects: np.ndarray, image_weights: np.ndarray
                  ) -> np.ndarray:
        """(n_occluders, OBSTACLE_SIZE): the obstacles nearest to the sight segments from the
        camera positions (n, 3) to the framed subjects (n, K, 3) (image weight > 0)."""
        if self.n_occluders == 0:
            return np.zeros((0, OBSTACLE_SIZE))
        framed = np.flatnonzero(np.asarray(image_weights) > 0)
        if framed.size == 0:
            return np.tile(FAR_OBSTACLE, (self.n_occluders, 1))
        start = np.asarray(cameras, float)[:, None, None, :]
        end = np.asarray(subjects, float)[:, framed, None, :]
        points = start + _SIGHT_FRACTIONS * (end - start)
        distances = signed_distances(points.reshape(-1, 3), self.rows)
        return nearest_slots(distances, self.rows, self.n_occluders, np.inf)

    def spreads(self, times_s: np.ndarray) -> np.ndarray:
        """The occlusion margin's planning spread (m) at each look-ahead time (s)."""
        return self.spread_m_s * np.asarray(times_s, float)
