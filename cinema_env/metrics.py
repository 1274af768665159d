"""Per-step framing geometry from ground truth: where each subject lands in each image.

Written once over CasADi (`dual`) so one compiled call per drone gives every subject's pixel,
depth and camera distance, and whether any part of every other drone's bounding sphere is in
the image (`cinema_env.visibility.sphere_in_image`). Frames as in `cinema_env.camera`; the
camera centre is the drone's position, as in the cost terms. `framed_values` reads a
per-subject error of the env's infos for analysis.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from cinema_env.camera import Intrinsics, camera_rotation, project
from cinema_env.model import DEFAULT_PARAMS, PX, PZ
from cinema_env.symbolic import dual
from cinema_env.visibility import sphere_in_image


@dual
def framing_geometry(
    x: ca.SX, subjects: ca.SX, others: ca.SX, intrinsics: Intrinsics,
    other_radius_m: float = DEFAULT_PARAMS.bounding_radius_m,
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """What drone state x (10,) sees of subjects (3,K) and other drones (3,J) (world, m).

    Returns subject pixels (2,K), subject depths (K,) along the optical axis, subject camera
    distances (K,) in m, and per other drone (J,) 1 when any part of its bounding sphere
    (`other_radius_m`) is in the image, else 0.
    """
    rotation = camera_rotation(x)
    position = x[PX : PZ + 1]
    subject_pixels, subject_depths, subject_distances = [], [], []
    for k in range(subjects.shape[1]):
        pixel, depth = project(rotation, position, subjects[:, k], intrinsics)
        subject_pixels.append(pixel)
        subject_depths.append(depth)
        subject_distances.append(ca.norm_2(subjects[:, k] - position))
    others_in_image = [
        sphere_in_image(rotation, position, others[:, j], intrinsics, other_radius_m)
        for j in range(others.shape[1])
    ]
    return (
        ca.horzcat(*subject_pixels) if subject_pixels else ca.SX(2, 0),
        ca.vertcat(*subject_depths) if subject_depths else ca.SX(0, 1),
        ca.vertcat(*subject_distances) if subject_distances else ca.SX(0, 1),
        ca.vertcat(*others_in_image) if others_in_image else ca.SX(0, 1),
    )


def framed_values(metrics: Mapping[str, Any], key: str) -> np.ndarray:
    """A per-subject metric of ``infos[agent]["metrics"]`` (``framing_error_px`` or
    ``distance_error_m``, (K,)) as floats with NaN for the subjects the shot does not frame
    (the infos hold 0.0 there, so that equal infos compare equal)."""
    return np.where(metrics["framed"], np.asarray(metrics[key], dtype=float), np.nan)
