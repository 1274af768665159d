"""Frame conversions between the project's frames and MAVLink's, in one place.

Project (docs/math.md): world ENU (x east, y north, z up), body FLU (x forward, y left, z up), Euler
angles roll, pitch, yaw applied as ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (so positive pitch = nose
down, positive roll = right side down, yaw counter-clockwise from east), gimbal pitch positive
= looking down, gimbal yaw positive = to the left of the nose.

MAVLink (PX4, ArduPilot): local frame NED (x north, y east, z down), body FRD (x forward,
y right, z down), the same ``Rz Ry Rx`` Euler sequence (so positive pitch = nose up, positive
roll = right side down, yaw clockwise from north), quaternions ``(w, x, y, z)`` rotating body
FRD vectors into NED; gimbal pitch positive = up, gimbal yaw positive = to the right.

Every map here is its own inverse, so each has one name for both directions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_SWAP_XY_NEGATE_Z = np.array([1, 0, 2])
_AXIS_SIGNS = np.array([1.0, 1.0, -1.0])


def wrap_angle(angle_rad: float) -> float:
    """An angle (rad) wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def enu_ned(vector: Sequence[float] | np.ndarray) -> np.ndarray:
    """A world vector (..., 3) between ENU and NED: (x, y, z) -> (y, x, -z)."""
    v = np.asarray(vector, dtype=float)
    return v[..., _SWAP_XY_NEGATE_Z] * _AXIS_SIGNS


def flu_frd(vector: Sequence[float] | np.ndarray) -> np.ndarray:
    """A body vector (..., 3), e.g. body rates (rad/s), between FLU and FRD: (x, -y, -z)."""
    return np.asarray(vector, dtype=float) * np.array([1.0, -1.0, -1.0])


def euler_enu_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float]:
    """Euler angles of one attitude between (ENU, FLU) and (NED, FRD).

    The same physical attitude reads ``(roll, -pitch, pi/2 - yaw)`` in the other pair of frames
    (yaw wrapped to [-pi, pi)); derived from ``R_ned = T R_enu S`` with ``T`` = `enu_ned` and
    ``S`` = `flu_frd` (tests/test_hardware_frames.py checks it against rotation matrices).
    """
    return roll_rad, -pitch_rad, wrap_angle(math.pi / 2 - yaw_rad)


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Quaternion (w, x, y, z) (4,) of ``Rz(yaw) Ry(pitch) Rx(roll)`` (any right-handed pair)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def euler_from_quaternion(q: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) (rad) of a quaternion (w, x, y, z), inverse of `quaternion_from_euler`
    for pitch in (-pi/2, pi/2); the quaternion need not be normalised."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def attitude_quaternion_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """MAVLink attitude quaternion (w, x, y, z), FRD -> NED, of project Euler angles (ENU/FLU)."""
    return quaternion_from_euler(*euler_enu_ned(roll_rad, pitch_rad, yaw_rad))


def attitude_from_quaternion_ned(q: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """Project Euler angles (roll, pitch, yaw) (rad, ENU/FLU) of a MAVLink quaternion."""
    return euler_enu_ned(*euler_from_quaternion(q))


def gimbal_mavlink(pitch_rad: float, yaw_rad: float) -> tuple[float, float]:
    """Gimbal (pitch, yaw) angles or rates between the project's (down, left positive) and
    MAVLink's (up, right positive, yaw relative to the vehicle's heading)."""
    return -pitch_rad, -yaw_rad
