"""Static obstacles as numbers for the planner and the reward: rows, signed distance, selection.

The scene's obstacles (`cinema_env.scene`: boxes with yaw, vertical cylinders, houses expanded
into wall boxes by `primitive_obstacles`, the same primitives the simulator builds) become rows
of OBSTACLE_SIZE numbers ``[cx, cy, cz, hx, hy, hz, cos yaw, sin yaw, rho]``: the centre
(world ENU, m), the half extents in the primitive's own frame (m; a cylinder has hx = hy = its
radius and hz = half its height), the yaw about z and the rounding radius rho of the
footprint's corners (m): 0 for a box, the radius for a cylinder (a square footprint rounded
by its half width is a disc).

`signed_distance` (written once in CasADi, numeric through `dual`) is the exact Euclidean
signed distance of a point to such a primitive (m; negative inside). Rows travel to the MPCC
as parameters, so the obstacles near a drone can change every control step without a rebuild.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from cinema_env.scene import Box, Cylinder, Obstacle, primitive_obstacles
from cinema_env.symbolic import array_buffer, dual, native

OBSTACLE_SIZE = 9
"""Numbers per obstacle row: centre (3), half extents (3), cos yaw, sin yaw, rounding radius."""
FAR_OBSTACLE = np.array([0.0, 0.0, -1.0e3, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0])
"""The row of an unused slot: a 2 m cube 1 km under the ground, never near anything."""


_EPS2 = 1e-16
"""Squared length (m^2) added under square roots so that their derivatives stay finite."""


class UnmodelledObstacleError(ValueError):
    """An obstacle the planner has no signed distance for (named in the message)."""


def planner_primitives(obstacles: tuple[Obstacle, ...]) -> tuple[Box | Cylinder, ...]:
    """The scene's obstacles as the boxes and cylinders the planner models (houses expanded);
    raises UnmodelledObstacleError naming every obstacle of another kind."""
    primitives = primitive_obstacles(obstacles)
    unknown = [o for o in primitives if not isinstance(o, (Box, Cylinder))]
    if unknown:
        names = ", ".join(f"{getattr(o, 'name', '?')!r} ({type(o).__name__})" for o in unknown)
        raise UnmodelledObstacleError(
            f"the planner cannot model obstacle(s) {names}: only boxes, cylinders and houses"
        )
    return primitives


def obstacle_row(obstacle: Box | Cylinder) -> np.ndarray:
    """The OBSTACLE_SIZE numbers of one primitive (see the module docstring)."""
    if isinstance(obstacle, Box):
        c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
        return np.array([*obstacle.center, *obstacle.half_extents, c, s, 0.0])
    x, y, z = obstacle.base_center
    r, half_height = obstacle.radius_m, obstacle.height_m / 2
    return np.array([x, y, z + half_height, r, r, half_height, 1.0, 0.0, r])


def obstacle_rows(obstacles: tuple[Obstacle, ...]) -> np.ndarray:
    """(P, OBSTACLE_SIZE) rows of every primitive of a scene, in `primitive_obstacles` order."""
    rows = [obstacle_row(o) for o in planner_primitives(obstacles)]
    return np.array(rows).reshape(len(rows), OBSTACLE_SIZE)


def _local(point: ca.SX, row: ca.SX) -> ca.SX:
    """A world point (3,) in the primitive's frame (centred, rotated by -yaw)."""
    d = point - row[0:3]
    c, s = row[6], row[7]
    return ca.vertcat(c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])


@dual
def signed_distance(point: ca.SX, row: ca.SX) -> ca.SX:
    """Signed distance (m) of a world point (3,) to the primitive of `row` (OBSTACLE_SIZE,):
    the Euclidean distance outside, minus the depth to the nearest face inside.

    The primitive is the vertical extrusion (half height hz) of a rectangle (half sides hx,
    hy) whose corners are rounded by rho. In its frame: the footprint's distance
    d_xy = ||max(q, 0)|| + min(max(q_x, q_y), 0) - rho with q = |local_xy| - (h_xy - rho), then
    d = ||max((d_xy, q_z), 0)|| + min(max(d_xy, q_z), 0) with q_z = |local_z| - hz: exact for
    boxes (rho = 0) and vertical cylinders (hx = hy = rho = r).
    """
    local = _local(point, row)
    rho = row[8]
    q_x, q_y = ca.fabs(local[0]) - (row[3] - rho), ca.fabs(local[1]) - (row[4] - rho)
    footprint = _outside_norm(q_x, q_y) + ca.fmin(ca.fmax(q_x, q_y), 0) - rho
    q_z = ca.fabs(local[2]) - row[5]
    return _outside_norm(footprint, q_z) + ca.fmin(ca.fmax(footprint, q_z), 0)


def _outside_norm(a: ca.SX, b: ca.SX) -> ca.SX:
    """||max((a, b), 0)||; the epsilon keeps the derivative finite at zero, removed again."""
    return ca.sqrt(ca.fmax(a, 0) ** 2 + ca.fmax(b, 0) ** 2 + _EPS2) - math.sqrt(_EPS2)


class MappedEvaluator:
    """A CasADi Function mapped over columns (`casadi.Function.map`), compiled
    (`cinema_env.symbolic.native`, CasADi's virtual machine without a compiler) and evaluated
    through CasADi's buffer API (`cinema_env.symbolic.array_buffer`: no per-call SWIG
    conversion)."""

    def __init__(self, mapped: ca.Function) -> None:
        self._inputs, self._outputs, self._buffer, self._run = array_buffer(native(mapped))

    def __call__(self, *columns: np.ndarray) -> np.ndarray:
        """The outputs (count,) for inputs given as (count, size) rows, one array per input."""
        for target, rows in zip(self._inputs, columns, strict=True):
            target[:] = np.ravel(rows)
        self._run()
        return self._outputs[0].copy()


@functools.cache
def _distance_map(points: int, count: int) -> MappedEvaluator:
    """`signed_distance` of `points` point columns to each of `count` row columns (point i,
    row j at output i count + j), built once per size."""
    point, row = ca.SX.sym("point", 3), ca.SX.sym("row", OBSTACLE_SIZE)
    single = ca.Function("obstacle_signed_distance", [point, row], [signed_distance(point, row)])
    to_rows = single.map(count, [True, False], [False])
    return MappedEvaluator(to_rows.map(points, [False, True], [False]))


def signed_distances(points: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(n, P) signed distances (m) of n world points (n, 3) to P rows (P, OBSTACLE_SIZE),
    from `signed_distance` evaluated over every pair."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    rows = np.asarray(rows, dtype=float).reshape(-1, OBSTACLE_SIZE)
    n, p = len(points), len(rows)
    if n == 0 or p == 0:
        return np.zeros((n, p))
    return _distance_map(n, p)(points, rows).reshape(n, p)


def nearest_slots(distances: np.ndarray, rows: np.ndarray, slots: int,
                  reach_m: float) -> np.ndarray:
    """(slots, OBSTACLE_SIZE): the rows whose smallest distance (over the n points of
    `distances` (n, P)) is within `reach_m`, nearest first, padded with FAR_OBSTACLE."""
    out = np.empty((slots, OBSTACLE_SIZE))
    out[:] = FAR_OBSTACLE
    if slots == 0 or rows.shape[0] == 0:
        return out
    closest = distances.min(axis=0)
    order = np.argsort(closest, kind="stable")[:slots]  # (those within reach come first)
    order = order[closest[order] <= reach_m]
    out[: len(order)] = rows[order]
    return out
