"""The MPCC's parameter vector: every run-time quantity of a built problem, by name.

`ParameterLayout` names the slices of the one parameter vector p that a built solver takes
(`controllers.mpcc_problem.MPCCProblem.p`): the drone's state, its rail, the subjects'
estimates, the framing targets, the weights, the other drones' plans, the obstacle rows and
the sight fractions. `pack` writes the numbers, `unpack_symbols` gives the symbols the problem
is written on. World ENU, SI units; matrices column-major.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from cinema_env.costs import OTHER_ROWS, TARGET_SIZE, WEIGHT_SIZE
from cinema_env.model import STATE_DIM
from cinema_env.obstacles import OBSTACLE_SIZE
from cinema_env.rails import RAIL_PARAM_SIZE


@dataclass(frozen=True)
class ParameterLayout:
    """Named slices of the solver's parameter vector (all world ENU, SI units).

    x0 (10,) drone state; theta0 (m); zoom0 (1 for a zooming drone, else 0 entries) its
    camera's zoom factor; subjects (6, K) columns [position, velocity] (constant
    velocity prediction p + k Ts v inside the problem); rail (RAIL_PARAM_SIZE,) local rail
    vector; targets (TARGET_SIZE, K); weights (WEIGHT_SIZE,); beta; others (3, (N+1) J) other
    drones' planned positions, column k J + j = drone j at stage k; other_views (3, (N+1) J)
    in the same columns: their planned camera yaw and pitch (rad), the cooperative factor and
    their zoom factor (rows 3..6 of `cinema_env.costs.OTHER_ROWS`); obstacles and occluders
    (OBSTACLE_SIZE, slots) obstacle rows (`cinema_env.obstacles`); sight (occluders, (N+1) K)
    the sight fractions (`cinema_env.occlusion.sight_fraction`), column k K + s = subject s at
    stage k; spread (1, N+1 with occluders, else 0) the occlusion cost's planning spread per
    stage (m, `cinema_env.occlusion.occlusion_residuals`). Matrices are column-major.
    """

    n_subjects: int
    n_others: int
    horizon: int
    n_obstacles: int = 0
    n_occluders: int = 0
    zoom: bool = False

    @property
    def fields(self) -> tuple[tuple[str, tuple[int, int]], ...]:
        k, j, n = self.n_subjects, self.n_others, self.horizon
        return (
            ("x0", (STATE_DIM, 1)),
            ("theta0", (1, 1)),
            ("zoom0", (int(self.zoom), 1)),
            ("subjects", (6, k)),
            ("rail", (RAIL_PARAM_SIZE, 1)),
            ("targets", (TARGET_SIZE, k)),
            ("weights", (WEIGHT_SIZE, 1)),
            ("beta", (1, 1)),
            ("others", (3, (n + 1) * j)),
            ("other_views", (OTHER_ROWS - 3, (n + 1) * j)),
            ("obstacles", (OBSTACLE_SIZE, self.n_obstacles)),
            ("occluders", (OBSTACLE_SIZE, self.n_occluders)),
            ("sight", (self.n_occluders, (n + 1) * k)),
            ("spread", (1, (n + 1) * int(self.n_occluders > 0))),
        )

    @cached_property
    def slices(self) -> dict[str, slice]:
        result, start = {}, 0
        for name, (rows, cols) in self.fields:
            result[name] = slice(start, start + rows * cols)
            start += rows * cols
        return result

    @property
    def size(self) -> int:
        return sum(rows * cols for _, (rows, cols) in self.fields)

    def pack(
        self, x0: np.ndarray, theta0: float, subjects: np.ndarray, rail: np.ndarray,
        targets: np.ndarray, weights: np.ndarray, beta: float, others: np.ndarray,
        other_views: np.ndarray | None = None, out: np.ndarray | None = None,
        obstacles: np.ndarray | None = None, occluders: np.ndarray | None = None,
        sight: np.ndarray | None = None, zoom0: float = 1.0,
        spread: np.ndarray | None = None,
    ) -> np.ndarray:
        """The parameter vector (size,).

        subjects (K, 6) world [position, velocity] rows; targets (K, TARGET_SIZE) rows (the
        observation's framing layout); others (N+1, J, 3) world positions per stage;
        other_views (N+1, J, 4) [camera yaw, camera pitch, cooperative factor, zoom factor]
        per stage (None: no cooperative term, zoom 1); zoom0 the drone's zoom factor (used
        where the layout zooms); obstacles and occluders (slots, OBSTACLE_SIZE) rows
        and sight (N+1, occluders, K) fractions (required when there are slots); spread (N+1,)
        the planning spread per stage (m; None: none; ignored without occluder slots).
        """
        p = np.empty(self.size) if out is None else out
        s = self.slices
        p[s["x0"]] = x0
        p[s["theta0"]] = theta0
        p[s["zoom0"]] = zoom0
        p[s["subjects"]] = np.ravel(subjects)
        p[s["rail"]] = rail
        p[s["targets"]] = np.ravel(targets)
        p[s["weights"]] = weights
        p[s["beta"]] = beta
        p[s["others"]] = np.ravel(others)
        if other_views is None:  # no cooperative term, zoom 1
            other_views = np.zeros((self.horizon + 1, self.n_others, OTHER_ROWS - 3)) + [0, 0, 0, 1]
        p[s["other_views"]] = np.ravel(other_views)
        ordered = None if sight is None else np.transpose(sight, (0, 2, 1))
        for name, rows in (("obstacles", obstacles), ("occluders", occluders),
                           ("sight", ordered)):
            if s[name].stop > s[name].start:
                if rows is None:
                    raise ValueError(f"the layout has {name} slots: pass their values")
                p[s[name]] = np.ravel(rows)
        if s["spread"].stop > s["spread"].start:
            p[s["spread"]] = 0.0 if spread is None else np.ravel(spread)
        return p

    def unpack_symbols(self, p: ca.SX) -> dict[str, ca.SX]:
        """Each field of a symbolic parameter vector at its documented shape."""
        return {
            name: ca.reshape(p[self.slices[name]], rows, cols)
            for name, (rows, cols) in self.fields
        }
