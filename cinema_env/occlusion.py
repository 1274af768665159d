"""Occlusion of a framed subject by static obstacles: one cost term and one geometric test.

The cost (`occlusion_cost`, CasADi, numeric through `dual`; the env's reward and the MPCC both
call it) penalises the camera-to-subject sight segment coming closer than OCCLUSION_MARGIN_M
to an obstacle (`cinema_env.obstacles` rows) or passing through it. Per obstacle it takes the
sight segment's point nearest (in the ground plane) to the obstacle's long horizontal axis
(a pillar's axis is its centre; a wall's runs along its length), measures the obstacle's
signed distance d there, and costs ``Q_o w_img max(0, margin - d)^2`` (m^2 times Q_o), with
w_img the subject's image weight, so unframed subjects cost nothing. Frames: world ENU (m).
A planner may widen the margin by a planning spread (m) at the sight point, scaled by its
fraction along the segment (`occlusion_residuals`' `spread`: where the subject's predicted
position may be off by sigma, the sight point at fraction s may be off by s sigma); the
reward's cost has none.

`sight_blocked` is the exact test of the metric `subject_unoccluded_fraction`: whether the
segment from the camera to the subject's centre meets an obstacle.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from cinema_env.obstacles import OBSTACLE_SIZE, MappedEvaluator, signed_distance
from cinema_env.symbolic import dual

OCCLUSION_MARGIN_M = 0.2
"""Clearance the sight segment should keep from an obstacle (m); a body's half-width."""
_SIGHT_RANGE = (0.02, 0.92)
"""The stretch of the sight segment (fractions from the camera) that is judged: a subject
standing near a wall is not occluded by it."""


def _clamp(value: ca.SX, low: float | ca.SX, high: float | ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(value, low), high)


def sight_fraction(camera: ca.SX, subject: ca.SX, row: ca.SX) -> ca.SX:
    """The fraction s of the sight segment camera -> subject (positions (3,)) whose ground
    projection is nearest the obstacle's long axis (Ericson's segment-segment closest points),
    clamped to the judged stretch."""
    hx, hy, c, s_yaw = row[3], row[4], row[6], row[7]
    along_x = hx >= hy
    half = ca.fabs(hx - hy)
    direction = ca.if_else(along_x, ca.vertcat(c, s_yaw), ca.vertcat(-s_yaw, c))
    p2 = row[0:2] - half * direction
    d1 = subject[0:2] - camera[0:2]
    d2 = 2 * half * direction
    r = camera[0:2] - p2
    a = ca.dot(d1, d1) + 1e-12
    e = ca.dot(d2, d2)
    f = ca.dot(d2, r)
    c1 = ca.dot(d1, r)
    b = ca.dot(d1, d2)
    denominator = a * e - b * b
    s_general = ca.if_else(denominator > 1e-9, _clamp((b * f - c1 * e) / (denominator + 1e-12),
                                                      0, 1), 0)
    t = (b * s_general + f) / (e + 1e-12)
    s_line = ca.if_else(t < 0, _clamp(-c1 / a, 0, 1),
                        ca.if_else(t > 1, _clamp((b - c1) / a, 0, 1), s_general))
    s_point = _clamp(-c1 / a, 0, 1)
    fraction = ca.if_else(e > 1e-9, s_line, s_point)
    return _clamp(fraction, *_SIGHT_RANGE)


def occlusion_depth(camera: ca.SX, subject: ca.SX, row: ca.SX, fraction: ca.SX,
                    spread: ca.SX | float = 0.0) -> ca.SX:
    """margin + fraction spread - d (m) at the point `fraction` of the way along the sight
    segment from the camera to the subject: positive when it passes within the margin (widened
    by the planning `spread`, m, of the subject's position) of the obstacle or through it."""
    point = camera + fraction * (subject - camera)
    return OCCLUSION_MARGIN_M + fraction * spread - signed_distance(point, row)


def occlusion_residuals(camera: ca.SX, subjects: ca.SX, image_weights: ca.SX, rows: ca.SX,
                        fractions: ca.SX, q_o: ca.SX, spread: ca.SX | float = 0.0) -> ca.SX:
    """r with ||r||^2 = `occlusion_cost`: sqrt(Q_o w_img,k) max(0, depth_kj) for subject k
    and row j, at the sight fractions (P, K) (`sight_fraction`; the MPCC passes them as
    parameters, computed at the plan it linearises about). `spread` (m, >= 0) widens the
    margin as in `occlusion_depth` (0 in `occlusion_cost`, the reward's)."""
    residuals = []
    for k in range(subjects.shape[1]):
        for j in range(rows.shape[1]):
            depth = occlusion_depth(camera, subjects[:, k], rows[:, j], fractions[j, k], spread)
            residuals.append(ca.sqrt(q_o * ca.fmax(image_weights[k], 0)) * ca.fmax(depth, 0))
    return ca.vertcat(*residuals) if residuals else ca.SX(0, 1)


def sight_fractions(camera: ca.SX, subjects: ca.SX, rows: ca.SX) -> ca.SX:
    """(P, K) `sight_fraction` of every row and subject."""
    return ca.vertcat(*[
        ca.horzcat(*[sight_fraction(camera, subjects[:, k], rows[:, j])
                     for k in range(subjects.shape[1])])
        for j in range(rows.shape[1])
    ])


@dual
def occlusion_cost(camera: ca.SX, subjects: ca.SX, image_weights: ca.SX, rows: ca.SX,
                   q_o: ca.SX) -> ca.SX:
    """Q_o sum over subjects k and obstacles j of w_img,k max(0, margin - d_kj)^2, d_kj the
    signed distance at the sight segment's point of `sight_fraction`.

    camera (3,) the camera position; subjects (3, K) positions; image_weights (K,) each
    subject's framing image weight (0 = unframed); rows (OBSTACLE_SIZE, P) obstacle rows.
    """
    fractions = sight_fractions(camera, subjects, rows)
    return ca.sumsqr(occlusion_residuals(camera, subjects, image_weights, rows, fractions, q_o))


@functools.cache
def _fraction_map(cameras: int, subjects: int, count: int) -> MappedEvaluator:
    """`sight_fraction` for `cameras` camera columns, each with its own `subjects` subject
    columns, to each of `count` row columns (camera i, subject k, row s at output
    (i subjects + k) count + s), built once per size."""
    camera, subject = ca.SX.sym("camera", 3), ca.SX.sym("subject", 3)
    row = ca.SX.sym("row", OBSTACLE_SIZE)
    single = ca.Function(
        "sight_fraction", [camera, subject, row], [sight_fraction(camera, subject, row)]
    )
    to_rows = single.map(count, [True, True, False], [False])
    to_subjects = to_rows.map(subjects, [True, False, True], [False])
    return MappedEvaluator(to_subjects.map(cameras, [False, False, True], [False]))


def sight_fraction_values(cameras: np.ndarray, subjects: np.ndarray, rows: np.ndarray
                          ) -> np.ndarray:
    """(n, S, K) `sight_fraction` for n camera positions (n, 3), their subjects (n, K, 3) and
    S rows (S, OBSTACLE_SIZE), evaluated over every combination in one mapped call."""
    cameras, subjects = np.asarray(cameras, float), np.asarray(subjects, float)
    rows = np.asarray(rows, float).reshape(-1, OBSTACLE_SIZE)
    n, k, s = len(cameras), subjects.shape[1], len(rows)
    if n * k * s == 0:
        return np.zeros((n, s, k))
    values = _fraction_map(n, k, s)(cameras, subjects, rows)
    return values.reshape(n, k, s).transpose(0, 2, 1)


def sight_blocked(camera: np.ndarray, subject: np.ndarray, rows: np.ndarray) -> bool:
    """True when the segment camera -> subject (world, m) meets any obstacle row (exact:
    slab clipping in each box's frame; the radial quadratic and the z slab for cylinders)."""
    camera, subject = np.asarray(camera, float), np.asarray(subject, float)
    for row in np.asarray(rows, float).reshape(-1, OBSTACLE_SIZE):
        c, s = row[6], row[7]
        rotate = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        start = rotate @ (camera - row[0:3])
        delta = rotate @ (subject - camera)
        if row[8] > 0:  # a rounded footprint: the planner's rows round only cylinders
            low, high = _slab(start[2], delta[2], row[5], 0.0, 1.0)
            a = delta[0] ** 2 + delta[1] ** 2
            b = 2 * (start[0] * delta[0] + start[1] * delta[1])
            q = start[0] ** 2 + start[1] ** 2 - row[3] ** 2
            if a < 1e-12:
                inside = q <= 0
            else:
                disc = b * b - 4 * a * q
                inside = disc >= 0
                if inside:
                    root = np.sqrt(disc)
                    low = max(low, (-b - root) / (2 * a))
                    high = min(high, (-b + root) / (2 * a))
        else:
            low, high, inside = 0.0, 1.0, True
            for axis in range(3):
                low, high = _slab(start[axis], delta[axis], row[3 + axis], low, high)
        if inside and low <= high:
            return True
    return False


def _slab(start: float, delta: float, half: float, low: float, high: float
          ) -> tuple[float, float]:
    """[low, high] clipped to the parameters where start + t delta lies in [-half, half]."""
    if abs(delta) < 1e-12:
        return (low, high) if abs(start) <= half else (1.0, 0.0)
    t0, t1 = (-half - start) / delta, (half - start) / delta
    return max(low, min(t0, t1)), min(high, max(t0, t1))


class TeamOcclusion:
    """The occlusion cost and the exact occlusion test for every drone against every obstacle
    of a scene (rows (P, OBSTACLE_SIZE)): what the env adds to each drone's reward terms."""

    def __init__(self, rows: np.ndarray) -> None:
        self.rows = np.asarray(rows, dtype=float).reshape(-1, OBSTACLE_SIZE)
        self._columns = np.ascontiguousarray(self.rows.T)

    def evaluate(self, cameras: np.ndarray, subjects: np.ndarray, image_weights: np.ndarray,
                 q_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """cameras (M, 3) and subjects (K, 3) world positions (m), image_weights (M, K), q_o
        (M,): (costs (M,), occluded (M, K) bool) with costs from `occlusion_cost`."""
        m, k = len(cameras), len(subjects)
        costs, occluded = np.zeros(m), np.zeros((m, k), dtype=bool)
        if self.rows.shape[0] == 0 or k == 0:
            return costs, occluded
        subject_columns = np.ascontiguousarray(np.asarray(subjects, dtype=float).T)
        for i in range(m):
            costs[i] = occlusion_cost(
                np.asarray(cameras[i], dtype=float), subject_columns,
                np.asarray(image_weights[i], dtype=float), self._columns, float(q_o[i]),
            )
            for s in range(k):
                occluded[i, s] = sight_blocked(cameras[i], subjects[s], self.rows)
        return costs, occluded
