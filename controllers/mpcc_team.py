"""The team's latest plans as each drone of Algorithm 2 sees the others.

`TeamPlans` keeps, per drone, the positions and camera views of its latest plan (world ENU,
per stage 0..N at t + k dt_s), updated whenever that plan changes (shifted at the start of a
control step, replaced by a fresh solve, dropped on a brake), so that every other drone reads
them without re-extracting them from the plan vector at each of its own solves.
"""

from __future__ import annotations

import numpy as np

from cinema_env.model import GIMBAL_PITCH, GIMBAL_YAW, PX, PZ, YAW
from controllers.mpcc_problem import ZOOM, MPCCProblem

VIEW_SIZE = 4
"""Per other drone and stage: camera yaw (rad), camera pitch (rad), the cooperative factor and
the zoom factor (rows 3..6 of `cinema_env.costs.OTHER_ROWS`)."""


class TeamPlans:
    """Every drone's published plan: positions (N+1, 3) and views (N+1, VIEW_SIZE).

    `cooperative[i, j]` is the factor drone i gives drone j's camera when j has a plan (1 for
    every drone in sequential mode, for the higher-priority drones j < i in priority mode).
    """

    def __init__(self, n_drones: int, horizon: int, priority: bool) -> None:
        self.n_drones = n_drones
        self._positions = np.zeros((n_drones, horizon + 1, 3))
        self._views = np.zeros((n_drones, horizon + 1, VIEW_SIZE))
        self._planned = np.zeros(n_drones, dtype=bool)
        index = np.arange(n_drones)
        self._other_rows = [np.delete(index, i) for i in range(n_drones)]
        self._cooperative = [
            (rows < i if priority else np.ones(len(rows), dtype=bool)).astype(float)
            for i, rows in enumerate(self._other_rows)
        ]

    def publish(self, drone: int, plan: np.ndarray | None, problem: MPCCProblem) -> None:
        """Record `drone`'s plan w of `problem` (None: it has none, the others then see its
        observed position and no camera)."""
        if plan is None:
            self._planned[drone] = False
            return
        states = plan[problem.state_index]
        self._positions[drone] = states[:, PX : PZ + 1]
        views = self._views[drone]
        views[:, 0] = states[:, YAW] + states[:, GIMBAL_YAW]
        views[:, 1] = states[:, GIMBAL_PITCH]
        views[:, 3] = states[:, ZOOM] if problem.config.zoom is not None else 1.0
        self._planned[drone] = True

    def clear(self) -> None:
        """Forget every plan."""
        self._planned[:] = False

    def others(self, drone: int, position: np.ndarray, offsets: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Every other drone per stage, in the observation's order: positions (N+1, J, 3)
        and views (N+1, J, VIEW_SIZE). A drone without a plan stands at `position` (3,) plus
        its row of the observation's `offsets` (J, 3) at every stage, with the cooperative
        factor 0 (its camera is unknown) and zoom 1."""
        rows = self._other_rows[drone]
        planned = self._planned[rows]
        positions = self._positions[rows].transpose(1, 0, 2)
        views = self._views[rows].transpose(1, 0, 2)
        views[:, :, 2] = self._cooperative[drone] * planned
        if not planned.all():
            unplanned = ~planned
            positions[:, unplanned] = position + offsets[unplanned]
            views[:, unplanned] = (0.0, 0.0, 0.0, 1.0)
        return positions, views
