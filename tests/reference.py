"""Independent numpy restatements of docs/math.md, written from the formulas, for the tests only."""

from __future__ import annotations

import math

import numpy as np

G = 9.81


def dynamics(x: np.ndarray, u: np.ndarray, drag: float, tau: float) -> np.ndarray:
    roll, pitch, yaw = x[5], x[6], x[7]
    a_body = G * np.array([math.tan(pitch), -math.tan(roll)])
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    a = rot @ a_body - drag * x[3:5]
    return np.array(
        [x[3], x[4], u[0], a[0], a[1], tau * (u[1] - roll), tau * (u[2] - pitch), u[3], u[4], u[5]]
    )


def camera_rotation(x: np.ndarray) -> np.ndarray:
    """World-to-optical rotation built from the camera's axes, not from matrix products."""
    yaw, pitch = x[7] + x[9], x[8]
    forward = np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    down = np.cross(forward, right)
    return np.vstack([right, down, forward])


def image_cost(rc, pc, ps, pixel, q, fx, fy, cx, cy) -> float:
    md = np.array([(pixel[0] - cx) / fx, (pixel[1] - cy) / fy, 1.0])
    ray = rc @ (ps - pc)
    eps = ray / np.linalg.norm(ray) - md / np.linalg.norm(md)
    return float(eps @ np.diag(q) @ eps)


def visibility_cost(rc, pc, pj, qv, slope, radius) -> float:
    view = rc.T @ np.array([0.0, 0.0, 1.0])
    rij = pj - pc
    depth = rij @ view
    d = np.linalg.norm(rij - depth * view) - depth * slope - radius
    return float(qv * d**2) if (d < 0 and depth > 0) else 0.0


def image_intrusions(rc, pc, pj, radius, width, height, fx, fy, cx, cy) -> np.ndarray:
    """(rho - d_e) / |r| for the left, right, top and bottom edges, each plane built from the
    rays through two image corners."""
    corners = [np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
               for u, v in ((0, 0), (width, 0), (width, height), (0, height))]
    centre = np.array([(width / 2 - cx) / fx, (height / 2 - cy) / fy, 1.0])
    ray = rc @ (pj - pc)
    values = []
    for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
        normal = np.cross(a, b)
        normal /= np.linalg.norm(normal)
        if normal @ centre > 0:
            normal = -normal
        values.append((radius - normal @ ray) / np.linalg.norm(ray))
    top, right, bottom, left = values
    return np.array([left, right, top, bottom])


def image_visibility(rc, pc, pj, radius, width, height, fx, fy, cx, cy, k, margin) -> float:
    """max(0, -log(sum exp(-k s)) / k + margin) over the edge intrusions s."""
    s = image_intrusions(rc, pc, pj, radius, width, height, fx, fy, cx, cy)
    return max(0.0, float(-np.log(np.sum(np.exp(-k * s))) / k + margin))


def learner_features(own, subjects, targets, point, tangent, others, fx, fy, cx, cy, width,
                     height) -> np.ndarray:
    """The observation's learner features from their definitions: per subject the clipped
    pinhole pixel (depth held at 5 cm), its error to the target, the depth and the distance
    error; the rail's lag and contour vector in (horizontal normal, vertical); unit bearings
    to the other drones in the optical frame. Subjects (K, 3), targets (K, 5), others (J, 3)."""
    x = np.zeros(10)
    x[7], x[8], x[9] = own[8], own[9], own[10]
    rc, p = camera_rotation(x), np.asarray(own[0:3])
    out = []
    for s, t in zip(subjects, targets, strict=True):
        ray = rc @ (s - p)
        z = max(ray[2], 0.05)
        u = min(max(fx * ray[0] / z + cx, -width), 2 * width)
        v = min(max(fy * ray[1] / z + cy, -height), 2 * height)
        out += [u, v, u - t[0], v - t[1], ray[2], np.linalg.norm(s - p) - t[2]]
    n = tangent / np.linalg.norm(tangent)
    r = point - p
    lag = r @ n
    contour = r - lag * n
    left = np.array([-n[1], n[0], 0.0]) / math.hypot(n[0], n[1])
    out += [lag, contour @ left, contour @ np.cross(n, left)]
    for q in others:
        out += list(rc @ (q - p) / np.linalg.norm(q - p))
    return np.array(out)
