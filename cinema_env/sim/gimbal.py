"""Kinematic stabilised gimbal: rate- and range-limited integration of the gimbal angles.

The camera's orientation is yaw (body yaw + gimbal yaw) about world z, then gimbal pitch about
the camera's right axis (positive = looking down); body roll and pitch do not move the image,
as with the Bebop 2's software-stabilised crop. The angles are relative to the body yaw (rad).
"""

from __future__ import annotations

from cinema_env.model import QuadrotorParams


class Gimbal:
    """Gimbal pitch and yaw (rad) of one drone, integrated from commanded rates (rad/s)."""

    __slots__ = ("pitch", "yaw", "_max_rate", "_pitch_range", "_yaw_range")

    def __init__(self, params: QuadrotorParams) -> None:
        self._max_rate = params.max_gimbal_rate_rad_s
        self._pitch_range = params.gimbal_pitch_range_rad
        self._yaw_range = params.gimbal_yaw_range_rad
        self.pitch = 0.0
        self.yaw = 0.0

    def reset(self, pitch: float, yaw: float) -> None:
        """Set the angles (rad), clipped to the gimbal's range."""
        self.pitch = min(max(pitch, self._pitch_range[0]), self._pitch_range[1])
        self.yaw = min(max(yaw, self._yaw_range[0]), self._yaw_range[1])

    def advance(self, pitch_rate: float, yaw_rate: float, duration_s: float) -> None:
        """Hold the rates (rad/s, clipped to the rate limit) for `duration_s` seconds.

        With rates held constant this equals integrating every physics step and clipping to
        the range after each, because clipping a monotone ramp commutes with the ramp.
        """
        limit = self._max_rate
        pitch_rate = min(max(pitch_rate, -limit), limit)
        yaw_rate = min(max(yaw_rate, -limit), limit)
        self.reset(self.pitch + pitch_rate * duration_s, self.yaw + yaw_rate * duration_s)
