"""Kinematic stabilised gimbals: rate- and range-limited integration of the gimbal angles.

The camera's orientation is yaw (body yaw + gimbal yaw) about world z, then gimbal pitch about
the camera's right axis (positive = looking down); body roll and pitch do not move the image,
as with the Bebop 2's software-stabilised crop. The angles are relative to the body yaw (rad).
"""

from __future__ import annotations

import numpy as np

from cinema_env.model import QuadrotorParams


class Gimbals:
    """Gimbal pitch and yaw (rad) of every drone of a team, integrated from commanded rates.

    `angles` (M, 2) holds [pitch, yaw] per drone (one array, updated in place); both axes
    share the rate limit `params.max_gimbal_rate_rad_s` and each has its range (`low`,
    `high`).
    """

    __slots__ = ("angles", "max_rate", "low", "high")

    def __init__(self, params: QuadrotorParams, n_drones: int) -> None:
        self.max_rate = params.max_gimbal_rate_rad_s
        self.low = np.array([params.gimbal_pitch_range_rad[0], params.gimbal_yaw_range_rad[0]])
        self.high = np.array([params.gimbal_pitch_range_rad[1], params.gimbal_yaw_range_rad[1]])
        self.angles = np.zeros((n_drones, 2))

    def reset(self, drone: int, pitch: float, yaw: float) -> None:
        """Set one drone's angles (rad), clipped to the gimbal's range."""
        self.angles[drone] = np.minimum(np.maximum([pitch, yaw], self.low), self.high)

    def advance(self, rates: np.ndarray, duration_s: float) -> None:
        """Hold every drone's rates (M, 2) [pitch, yaw] (rad/s, clipped to the rate limit) for
        `duration_s` seconds.

        With rates held constant this equals integrating every physics step and clipping to
        the range after each, because clipping a monotone ramp commutes with the ramp.
        """
        limit = self.max_rate
        held = np.minimum(np.maximum(rates, -limit), limit)
        np.minimum(
            np.maximum(self.angles + held * duration_s, self.low), self.high, out=self.angles
        )
