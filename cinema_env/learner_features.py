"""Observation features a learner can use: the cost terms' own quantities, seen by the drone.

A policy that maps observations to actions through a small network learns far faster from the
errors its reward is made of than from raw positions it must first push through a camera
model. These features are those errors, computed from what the drone knows (its own state and
each subject's Kalman estimate) by the functions the reward and the MPCC call:

- per subject (`SUBJECT_FEATURES`, K x 6): its image position u, v (px) through the drone's
  live camera (`cinema_env.camera.ray_pixel`, the pinhole of `project`), the error of that
  position to the shot's target pixel (u - u_target, v - v_target; px), its depth along the
  optical axis (m; <= 0 behind the camera) and its distance error (m; `costs.distance_error`,
  the residual of eq. 2). The depth under the pinhole is floored at `MIN_FEATURE_DEPTH_M` and
  each pixel coordinate is clipped to `PIXEL_FEATURE_MARGIN` image sizes beyond the image's
  edges, so that a subject beside or behind the camera gives a bounded value on the side it
  lies (the depth tells which);
- the rail errors (`RAIL_FEATURES`, 3): the lag error e_l (m) of eq. 5 at theta* (positive
  where the rail point lies ahead of the drone) and the contour vector r - e_l n of eq. 5
  (`rails.lag_contour_vector`, r = rail point - drone) in the rail's frame: its component
  along the horizontal normal z x n (m; positive where the rail lies to the left of the
  direction of travel) and along n x (z x n)/|z x n| (m; positive where the rail lies above);
- per other drone (`BEARING_FEATURES`, M-1 x 3): the unit vector to it in the camera's optical
  frame (x right, y down, z forward; `cinema_env.camera`), in drone-index order skipping self.

Frames: world ENU, metres, radians, pixels as in `cinema_env.camera`.
"""

from __future__ import annotations

import casadi as ca

from cinema_env.camera import Intrinsics, camera_rotation_from_angles, ray_pixel
from cinema_env.costs import distance_error
from cinema_env.rails import lag_contour_vector
from cinema_env.symbolic import dual

SUBJECT_FEATURES = 6
"""Per subject: u, v (px), u error, v error (px), depth (m), distance error (m)."""
RAIL_FEATURES = 3
"""Lag error, contour error along the rail's horizontal normal and along its vertical (m)."""
BEARING_FEATURES = 3
"""Per other drone: the unit vector to it in the optical frame."""
MIN_FEATURE_DEPTH_M = 0.05
"""Depth (m) under which the pinhole of a subject's image position is held."""
PIXEL_FEATURE_MARGIN = 1.0
"""Image sizes beyond each edge at which a subject's image position saturates."""
_HORIZONTAL_EPS = 1e-12
"""Keeps the horizontal normal of a vertical rail tangent finite (its value is then 0)."""


@dual
def learner_features(
    own: ca.SX, subjects: ca.SX, targets: ca.SX, rail_point: ca.SX, rail_tangent: ca.SX,
    others: ca.SX, zoom: ca.SX, intrinsics: Intrinsics,
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The features of one drone (see the module docstring).

    own (11,): position, velocity, attitude (roll, pitch, yaw), gimbal (pitch, yaw), as the
    observation holds them (world); subjects (3, K) the subjects' estimated positions (world);
    targets (TARGET_SIZE, K) the framing targets (`costs.targets_array`); rail_point,
    rail_tangent (3,) the rail's point and tangent at theta* (world); others (3, M-1) the other
    drones' positions (world); zoom the camera's zoom factor (1 = widest) at which
    `intrinsics` (the widest lens's) is used.

    Returns the subject features (SUBJECT_FEATURES, K), the rail errors (RAIL_FEATURES,) and
    the bearings (BEARING_FEATURES, M-1).
    """
    live = intrinsics.at_zoom(zoom)
    position = own[0:3]
    rotation = camera_rotation_from_angles(own[8] + own[10], own[9])
    low_u = -PIXEL_FEATURE_MARGIN * live.width_px
    high_u = (1 + PIXEL_FEATURE_MARGIN) * live.width_px
    low_v = -PIXEL_FEATURE_MARGIN * live.height_px
    high_v = (1 + PIXEL_FEATURE_MARGIN) * live.height_px
    columns = []
    for k in range(subjects.shape[1]):
        ray = rotation @ (subjects[:, k] - position)
        held = ca.vertcat(ray[0], ray[1], ca.fmax(ray[2], MIN_FEATURE_DEPTH_M))
        pixel = ray_pixel(held, live)
        u = ca.fmin(ca.fmax(pixel[0], low_u), high_u)
        v = ca.fmin(ca.fmax(pixel[1], low_v), high_v)
        columns.append(ca.vertcat(
            u, v, u - targets[0, k], v - targets[1, k], ray[2],
            distance_error(position, subjects[:, k], targets[2, k]),
        ))
    lag, contour = lag_contour_vector(rail_point, rail_tangent, position)
    n = rail_tangent / ca.norm_2(rail_tangent)
    horizontal = ca.vertcat(-n[1], n[0], 0) / ca.sqrt(n[0] ** 2 + n[1] ** 2 + _HORIZONTAL_EPS)
    vertical = ca.cross(n, horizontal)
    rail = ca.vertcat(lag, ca.dot(contour, horizontal), ca.dot(contour, vertical))
    bearings = []
    for j in range(others.shape[1]):
        ray = rotation @ (others[:, j] - position)
        bearings.append(ray / ca.fmax(ca.norm_2(ray), 1e-6))
    return (
        ca.horzcat(*columns) if columns else ca.SX(SUBJECT_FEATURES, 0),
        rail,
        ca.horzcat(*bearings) if bearings else ca.SX(BEARING_FEATURES, 0),
    )
