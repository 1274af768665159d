"""Mutual visibility against the real image rectangle: a drone's bounding sphere and the frustum.

The image of a pinhole camera (`cinema_env.camera`) is the pyramid bounded by four planes
through the camera centre, one per image edge. In the optical frame (x right, y down, z out of
the lens) with normalised edge coordinates a_l = -cx/fx, a_r = (W - cx)/fx, b_t = -cy/fy and
b_b = (H - cy)/fy, the outward unit normals are

    n_l = (-1, 0, a_l) / sqrt(1 + a_l^2)      n_r = (1, 0, -a_r) / sqrt(1 + a_r^2)
    n_t = (0, -1, b_t) / sqrt(1 + b_t^2)      n_b = (0, 1, -b_b) / sqrt(1 + b_b^2)

For another drone at r = R_c (p_j - p_c) (optical frame, m) with bounding radius rho (m), the
signed distance of its centre to plane e is d_e = n_e . r (positive outside). The sphere
reaches the inner side of plane e when d_e < rho, and the image when it does so for all four.
Scaled by the range |r|, the **intrusion** through plane e,

    s_e = (rho - d_e) / |r|        (dimensionless; ~ radians of view angle),

is the angle the drone would have to move (as seen from the camera) to clear that edge, so
the measure is scale-free: a drone far away costs what a near one at the same place in the
image costs, and a drone that fills more of the image (a near one) costs more.

The cost's residual is h = max(0, softmin_k(s_l, s_r, s_t, s_b) + margin), with the smooth
minimum softmin_k(s) = -log(sum_e exp(-k s_e)) / k (k = `SOFTMIN_SHARPNESS` per radian, which
lies below the true minimum by at most log(4)/k at the image's diagonals; `MARGIN_RAD` covers
that): the distance to the nearest exit, positive while any part of the sphere (plus the
margin) is in the image. h is continuous, h^2 has a continuous gradient (as eq. 10's d_surf^2
has), and the Gauss-Newton residual is h itself. `sphere_in_image` is the sharp 0/1 test (all
four s_e > 0, no margin) that the metrics use. Points behind the camera lie outside a side
plane (the four planes bound only z > 0), so no separate near plane is needed.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from cinema_env.camera import Intrinsics

SOFTMIN_SHARPNESS = 30.0
"""k of the smooth minimum over the four edges (1/rad): log(2)/k = 0.023 rad at a corner."""
MARGIN_RAD = 0.03
"""Clearance the cost asks for beyond the image edge (rad; about 15 px on the Bebop 2)."""


def _edge_normals(intrinsics: Intrinsics) -> list[tuple[Any, Any, Any]]:
    """Outward unit normals (optical frame) of the left, right, top and bottom planes (CasADi
    expressions where the focal lengths are symbols: a zooming camera)."""
    a_l = -intrinsics.cx / intrinsics.fx
    a_r = (intrinsics.width_px - intrinsics.cx) / intrinsics.fx
    b_t = -intrinsics.cy / intrinsics.fy
    b_b = (intrinsics.height_px - intrinsics.cy) / intrinsics.fy
    raw = [(-1.0, 0.0, a_l), (1.0, 0.0, -a_r), (0.0, -1.0, b_t), (0.0, 1.0, -b_b)]
    normals = []
    for x, y, z in raw:
        norm = ca.sqrt(x * x + y * y + z * z)
        normals.append((x / norm, y / norm, z / norm))
    return normals


def edge_intrusions(
    rotation: ca.SX, camera_position: ca.SX, other_position: ca.SX, intrinsics: Intrinsics,
    radius_m: float,
) -> list[ca.SX]:
    """s_e (dimensionless) of the module docstring for the left, right, top, bottom edges.

    `rotation` R_c (3,3) world to optical; positions (3,) world ENU (m); `radius_m` the other
    drone's bounding radius. Positive s_e: part of the sphere is on the image side of edge e.
    """
    ray = rotation @ (other_position - camera_position)
    range_m = ca.sqrt(ca.sumsqr(ray) + 1e-9)
    return [
        (radius_m - (nx * ray[0] + ny * ray[1] + nz * ray[2])) / range_m
        for nx, ny, nz in _edge_normals(intrinsics)
    ]


def image_visibility_residual(
    rotation: ca.SX, camera_position: ca.SX, other_position: ca.SX, intrinsics: Intrinsics,
    radius_m: float,
) -> ca.SX:
    """h = max(0, softmin_k(s_e) + margin) (dimensionless, ~ rad): how far the other drone's
    sphere (plus `MARGIN_RAD`) reaches into the image; 0 when it is clear of it."""
    intrusions = edge_intrusions(rotation, camera_position, other_position, intrinsics, radius_m)
    k = SOFTMIN_SHARPNESS
    softmin = -ca.log(sum(ca.exp(-k * s) for s in intrusions)) / k
    return ca.fmax(softmin + MARGIN_RAD, 0)


def sphere_in_image(
    rotation: ca.SX, camera_position: ca.SX, other_position: ca.SX, intrinsics: Intrinsics,
    radius_m: float,
) -> ca.SX:
    """1 when any part of the other drone's bounding sphere lies inside the image's pyramid
    (all four s_e > 0; the plane test, which also counts a sphere just outside a corner's
    diagonal), else 0."""
    intrusions = edge_intrusions(rotation, camera_position, other_position, intrinsics, radius_m)
    inside = intrusions[0] > 0
    for s in intrusions[1:]:
        inside = ca.logic_and(inside, s > 0)
    return ca.if_else(inside, 1, 0)
