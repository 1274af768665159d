"""A zooming drone's zoom factor (`cinema_env.zoom`) as the commands its camera takes.

MAVLink's camera protocol: ``MAV_CMD_SET_CAMERA_ZOOM`` (COMMAND_LONG 531) with param1
``ZOOM_TYPE_RANGE`` and param2 the zoom as a percentage of the camera's full range (0 = widest,
100 = the camera's largest zoom factor, linear in the factor: `zoom_percent`). Olympe (ANAFI):
``camera.set_zoom_target(cam_id, control_mode="level", target)``, whose level is the zoom
factor itself (1 = no zoom). Links send the factor the env's zoom state reaches each control
step (`cinema_env.zoom.ZoomBank`), so the camera's zoom follows the planned, rate-limited
trajectory; an unchanged level (`ZoomDeduplicator`) is not sent again.
"""

from __future__ import annotations

import math

from cinema_env.zoom import BEBOP2_ZOOM, ZoomLimits

ZOOM_PERCENT_QUANTUM = 0.1
"""A zoom level closer than this (percent of the range) to the last one sent is not re-sent."""


def zoom_percent(zoom: float, limits: ZoomLimits = BEBOP2_ZOOM) -> float:
    """MAVLink's ZOOM_TYPE_RANGE value (percent, 0..100) of zoom factor `zoom` on a camera
    with `limits` (clipped to its range); ValueError when `zoom` is not a finite number."""
    if not math.isfinite(zoom):
        raise ValueError(f"zoom factor must be a finite number, got {zoom!r}")
    fraction = (zoom - 1.0) / (limits.max_factor - 1.0)
    return 100.0 * min(max(fraction, 0.0), 1.0)


def zoom_from_percent(percent: float, limits: ZoomLimits = BEBOP2_ZOOM) -> float:
    """The zoom factor a ZOOM_TYPE_RANGE percentage means on a camera with `limits`."""
    return 1.0 + min(max(percent, 0.0), 100.0) / 100.0 * (limits.max_factor - 1.0)


class ZoomDeduplicator:
    """Says whether a zoom level differs enough from the last one sent to be sent."""

    def __init__(self, quantum: float) -> None:
        self.quantum = quantum
        self.last: float | None = None

    def fresh(self, level: float) -> bool:
        """True (and remembered as sent) when `level` is the first or differs from the last
        sent by at least the quantum."""
        if self.last is not None and abs(level - self.last) < self.quantum:
            return False
        self.last = level
        return True
