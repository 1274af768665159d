"""Per-step framing geometry from ground truth: where each subject lands in each image.

Written once over CasADi (`dual`) so one compiled call per drone gives every subject's pixel,
depth and camera distance, and every other drone's pixel and depth. Frames as in
`cinema_env.camera`; the camera centre is the drone's position, as in the cost terms.
`framed_values` reads a per-subject error of the env's infos for analysis.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from cinema_env.camera import Intrinsics, camera_rotation, project
from cinema_env.model import PX, PZ
from cinema_env.symbolic import dual


@dual
def framing_geometry(
    x: ca.SX, subjects: ca.SX, others: ca.SX, intrinsics: Intrinsics
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """Pixels and depths of subjects (3,K) and other drones (3,J) seen by drone state x (10,).

    Returns subject pixels (2,K), subject depths (K,) along the optical axis, subject camera
    distances (K,) in m, other-drone pixels (2,J) and depths (J,).
    """
    rotation = camera_rotation(x)
    position = x[PX : PZ + 1]
    subject_pixels, subject_depths, subject_distances = [], [], []
    for k in range(subjects.shape[1]):
        pixel, depth = project(rotation, position, subjects[:, k], intrinsics)
        subject_pixels.append(pixel)
        subject_depths.append(depth)
        subject_distances.append(ca.norm_2(subjects[:, k] - position))
    other_pixels, other_depths = [], []
    for j in range(others.shape[1]):
        pixel, depth = project(rotation, position, others[:, j], intrinsics)
        other_pixels.append(pixel)
        other_depths.append(depth)
    return (
        ca.horzcat(*subject_pixels) if subject_pixels else ca.SX(2, 0),
        ca.vertcat(*subject_depths) if subject_depths else ca.SX(0, 1),
        ca.vertcat(*subject_distances) if subject_distances else ca.SX(0, 1),
        ca.horzcat(*other_pixels) if other_pixels else ca.SX(2, 0),
        ca.vertcat(*other_depths) if other_depths else ca.SX(0, 1),
    )


def framed_values(metrics: Mapping[str, Any], key: str) -> np.ndarray:
    """A per-subject metric of ``infos[agent]["metrics"]`` (``framing_error_px`` or
    ``distance_error_m``, (K,)) as floats with NaN for the subjects the shot does not frame
    (the infos hold 0.0 there, so that equal infos compare equal)."""
    return np.where(metrics["framed"], np.asarray(metrics[key], dtype=float), np.nan)
