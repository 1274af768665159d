"""Rendering PyBullet images through pinhole cameras: view and projection matrices, views.

Frames: world ENU; camera optical frame with z out of the lens, x right and y down in the
image; pixels (u right, v down) with the origin at the top-left corner of the image, so that a
point at optical coordinates (X, Y, Z) lands at u = fx X / Z + cx, v = fy Y / Z + cy.

PyBullet expects OpenGL matrices (column-major, 16 floats). The OpenGL eye frame looks down
its -z with y up, i.e. it is the optical frame turned by pi about x: ``R_gl = R_opt diag(1, -1,
-1)``. The projection matrix maps the eye frame to clip space so that normalised device
coordinates are ``x_ndc = 2 u / W - 1`` and ``y_ndc = 1 - 2 v / H`` (image row 0 at the top).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from cinema_env.model import QuadrotorParams

LENS_CLEARANCE_M = 0.03
"""Distance of the optical centre in front of the drone's nose (m), so its own body never
blocks its camera."""

_GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0])


def lens_offset_m(params: QuadrotorParams) -> float:
    """Distance (m) of the optical centre ahead of the body centre along body +x."""
    return params.body_half_extents_m[0] + LENS_CLEARANCE_M


def view_matrix(position: np.ndarray, R_world_from_optical: np.ndarray) -> list[float]:
    """OpenGL view matrix (16 floats, column-major) of a camera at `position` (3,) world with
    orientation `R_world_from_optical` (3,3)."""
    r_gl = np.asarray(R_world_from_optical, dtype=float) @ _GL_FROM_OPTICAL
    view = np.eye(4)
    view[:3, :3] = r_gl.T
    view[:3, 3] = -r_gl.T @ np.asarray(position, dtype=float)
    return view.T.ravel().tolist()


def projection_matrix(
    fx: float, fy: float, cx: float, cy: float, width: int, height: int, near: float, far: float
) -> list[float]:
    """OpenGL projection matrix (16 floats, column-major) of pinhole intrinsics (pixels).

    Derivation: with eye coordinates (xg, yg, zg) = (X, -Y, -Z) and w_clip = -zg = Z,
    x_ndc = 2 u / W - 1 = (2 fx / W) X / Z + (2 cx / W - 1) gives P[0,0] = 2 fx / W and
    P[0,2] = 1 - 2 cx / W; y_ndc = 1 - 2 v / H gives P[1,1] = 2 fy / H and
    P[1,2] = 2 cy / H - 1; depth is the standard OpenGL mapping of [near, far] to [-1, 1].
    """
    proj = np.zeros((4, 4))
    proj[0, 0] = 2.0 * fx / width
    proj[0, 2] = 1.0 - 2.0 * cx / width
    proj[1, 1] = 2.0 * fy / height
    proj[1, 2] = 2.0 * cy / height - 1.0
    proj[2, 2] = -(far + near) / (far - near)
    proj[2, 3] = -2.0 * far * near / (far - near)
    proj[3, 2] = -1.0
    return proj.T.ravel().tolist()


def _image(
    client: BulletClient, width: int, height: int, view: list[float], projection: list[float]
) -> tuple[np.ndarray, np.ndarray]:
    renderer = (
        pb.ER_BULLET_HARDWARE_OPENGL
        if client.getConnectionInfo()["connectionMethod"] == pb.GUI
        else pb.ER_TINY_RENDERER
    )
    _, _, rgba, _, segmentation = client.getCameraImage(
        width, height, viewMatrix=view, projectionMatrix=projection, renderer=renderer,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
    mask = np.asarray(segmentation, dtype=np.int32).reshape(height, width)
    return np.ascontiguousarray(rgb), mask


def render_view(
    client: BulletClient,
    position: np.ndarray,
    R_world_from_optical: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    width: int,
    height: int,
    near: float = 0.05,
    far: float = 100.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The image of a pinhole camera: rgb uint8 (H,W,3) and segmentation int32 (H,W).

    The segmentation holds the PyBullet body unique id seen at each pixel (-1 for the sky);
    `World.bodies` maps ids to actors, drones and obstacles. Near and far planes in metres.
    ER_TINY_RENDERER in DIRECT mode, ER_BULLET_HARDWARE_OPENGL in the GUI.
    """
    view = view_matrix(position, R_world_from_optical)
    projection = projection_matrix(fx, fy, cx, cy, width, height, near, far)
    return _image(client, width, height, view, projection)


def overview_view(
    client: BulletClient,
    target: np.ndarray,
    distance_m: float,
    yaw_rad: float,
    pitch_rad: float,
    width: int = 640,
    height: int = 480,
    vertical_fov_rad: float = math.radians(60.0),
) -> tuple[np.ndarray, np.ndarray]:
    """A third-person view of the set: rgb uint8 (H,W,3) and segmentation int32 (H,W).

    The camera looks at `target` (3,) world from `distance_m` away; `yaw_rad` is the heading
    of its viewing direction about world z (0 = looking towards +x) and `pitch_rad` how far it
    looks down (positive = down).
    """
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cyaw, syaw = math.cos(yaw_rad), math.sin(yaw_rad)
    forward = np.array([cp * cyaw, cp * syaw, -sp])
    right = np.array([syaw, -cyaw, 0.0])
    down = np.cross(forward, right)
    rotation = np.column_stack([right, down, forward])
    position = np.asarray(target, dtype=float) - distance_m * forward
    f = (height / 2) / math.tan(vertical_fov_rad / 2)
    return render_view(
        client, position, rotation, f, f, width / 2, height / 2, width, height, 0.05, 200.0
    )
