"""Pinhole camera on a stabilised 2-axis gimbal: intrinsics, R_c(x), projection, view cone.

Frames: world ENU; camera optical frame with z out of the lens, x right and y down in the
image; pixels (u right, v down) with the origin at the top-left corner. The gimbal is
stabilised: the optical frame is yaw (body yaw + gimbal yaw) about world z, then gimbal pitch
about the camera's right axis (positive = looking down); body roll and pitch do not move it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from cinema_env.model import GIMBAL_PITCH, GIMBAL_YAW, YAW
from cinema_env.symbolic import dual

# Optical axes expressed in the level camera frame (FLU): x_opt = right = -y, y_opt = down = -z,
# z_opt = forward = x. Columns of this matrix are the optical axes in FLU.
_OPTICAL_IN_FLU = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels: image size, focal lengths and principal point.

    `zoom` is the digital zoom factor these focal lengths include (1: the lens's widest
    setting): fx = zoom fx_wide. It and the focal lengths may be CasADi symbols (a zooming
    camera's live intrinsics inside a cost or a plan, `at_zoom`); the image size and the
    principal point are fixed (a crop keeps its centre and output resolution).
    """

    width_px: int
    height_px: int
    fx: Any
    fy: Any
    cx: float
    cy: float
    zoom: Any = 1.0

    @classmethod
    def from_fov(cls, width_px: int, height_px: int, horizontal_fov_rad: float) -> Intrinsics:
        """Square pixels, principal point at the centre, the given horizontal field of view."""
        f = (width_px / 2) / math.tan(horizontal_fov_rad / 2)
        return cls(width_px, height_px, f, f, width_px / 2, height_px / 2)

    def scaled(self, width_px: int) -> Intrinsics:
        """The same camera at another resolution (aspect ratio and zoom kept)."""
        s = width_px / self.width_px
        return Intrinsics(
            width_px, round(self.height_px * s), self.fx * s, self.fy * s, self.cx * s,
            self.cy * s, self.zoom,
        )

    def at_zoom(self, zoom: Any) -> Intrinsics:
        """The same camera at digital zoom factor `zoom` (1: widest; a number or a CasADi
        symbol): focal lengths zoom / self.zoom times these, image and principal point kept."""
        s = zoom / self.zoom
        return Intrinsics(
            self.width_px, self.height_px, self.fx * s, self.fy * s, self.cx, self.cy, zoom
        )

    @property
    def horizontal_fov_rad(self) -> float:
        return 2 * math.atan(self.width_px / (2 * self.fx))

    @property
    def vertical_fov_rad(self) -> float:
        return 2 * math.atan(self.height_px / (2 * self.fy))


BEBOP2_INTRINSICS = Intrinsics.from_fov(856, 480, math.radians(80.0))
"""Bebop 2 video stream: 856 x 480 px H.264, horizontal FOV of the stabilised crop about
80 degrees (Parrot spec of the de-warped stream)."""


@dual
def camera_rotation(x: ca.SX) -> ca.SX:
    """R_c(x) (3,3): rotates world vectors into the optical frame, for drone state x (10,)."""
    yaw = x[YAW] + x[GIMBAL_YAW]
    pitch = x[GIMBAL_PITCH]
    return camera_rotation_from_angles(yaw, pitch)


def camera_rotation_from_angles(yaw: ca.SX, pitch: ca.SX) -> ca.SX:
    """R_c (3,3) for camera yaw about world z and pitch (positive down) about its right axis."""
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    rz = ca.vertcat(ca.horzcat(cy, -sy, 0), ca.horzcat(sy, cy, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cp, 0, sp), ca.horzcat(0, 1, 0), ca.horzcat(-sp, 0, cp))
    world_from_optical = rz @ ry @ ca.DM(_OPTICAL_IN_FLU)
    return world_from_optical.T


@dual
def project(
    rotation: ca.SX, camera_position: ca.SX, point: ca.SX, intrinsics: Intrinsics
) -> tuple[ca.SX, ca.SX]:
    """Pixel (2,) of a world point (3,) and its depth along the optical axis (m).

    `rotation` is R_c (3,3). A depth <= 0 flags a point behind the camera; its pixel is then
    meaningless.
    """
    ray = rotation @ (point - camera_position)
    return ray_pixel(ray, intrinsics), ray[2]


def ray_pixel(ray: ca.SX, intrinsics: Intrinsics) -> ca.SX:
    """The pinhole: pixel (2,) of a ray (3,) in the optical frame (x right, y down, z forward),
    u = fx x / z + cx, v = fy y / z + cy."""
    return ca.vertcat(
        intrinsics.fx * ray[0] / ray[2] + intrinsics.cx,
        intrinsics.fy * ray[1] / ray[2] + intrinsics.cy,
    )


@dual
def back_project(
    rotation: ca.SX, camera_position: ca.SX, pixel: ca.SX, depth: ca.SX, intrinsics: Intrinsics
) -> ca.SX:
    """World point (3,) seen at `pixel` (2,) at `depth` (m) along the optical axis."""
    ray = ca.vertcat(
        (pixel[0] - intrinsics.cx) / intrinsics.fx, (pixel[1] - intrinsics.cy) / intrinsics.fy, 1
    )
    return camera_position + rotation.T @ (ray * depth)


def viewing_direction(rotation: ca.SX) -> ca.SX:
    """r_view = R_c^T e_z (3,): the optical axis in the world."""
    return rotation[2, :].T


def cone_slope(intrinsics: Intrinsics) -> Any:
    """Radius of the view cone per metre of depth: max(Cx, Cy) / max(fx, fy) (docs/math.md);
    a CasADi expression where the focal lengths are symbols (a zooming camera)."""
    return max(intrinsics.cx, intrinsics.cy) / ca.fmax(intrinsics.fx, intrinsics.fy)


def in_image(pixel: np.ndarray, depth: float, intrinsics: Intrinsics) -> bool:
    """True when a projected point is in front of the camera and inside the image."""
    u, v = float(pixel[0]), float(pixel[1])
    return depth > 0 and 0 <= u < intrinsics.width_px and 0 <= v < intrinsics.height_px
