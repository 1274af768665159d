"""`SafeLink`: the safety layer every flight goes through, around any `Link`.

- Limits: each input is clamped to the model's box (+-`QuadrotorParams.input_scale`) and
  gimbal rates that push past the gimbal's range are zeroed, before the link sees them.
- Watchdog: no fresh `send_input` for `SafetyConfig.watchdog_s` while in control -> the level
  hover input (zero climb rate, level attitude, no yaw or gimbal rate); fresh inputs resume.
- Geofence: telemetry outside the fence box (less `fence_margin_m`) -> the autopilot lands
  (it brakes, holds x-y and descends); later inputs are ignored (latched).
- Stale telemetry while in control (older than `telemetry_timeout_s`) -> land, latched.
- `emergency_land(reason)`: e.g. the MPCC's alarm; latched as well.
- Dry run: the wrapped link transmits nothing (MAVLink: not even heartbeats) and only logs.

A monitor thread at `check_hz` runs the watchdog, geofence and staleness checks, so they act
even while the policy is stuck in a solve. Every intervention is logged and kept in `events`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from cinema_env.hardware.link import DroneTelemetry, Link, LinkStatus
from cinema_env.model import (
    DEFAULT_PARAMS,
    INPUT_DIM,
    U_GIMBAL_PITCH_RATE,
    U_GIMBAL_YAW_RATE,
    QuadrotorParams,
)
from cinema_env.scene import FlightVolume

_LOG = logging.getLogger(__name__)

HOVER_INPUT = np.zeros(INPUT_DIM)
"""Level, zero climb rate, no yaw or gimbal motion (physical input u of `cinema_env.model`)."""


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of `SafeLink` (seconds, metres, Hz)."""

    fence: FlightVolume = field(default_factory=FlightVolume)
    """World ENU box the drone must stay in, e.g. the scenario's flight volume."""
    fence_margin_m: float = 0.0
    """Shrinks the fence on every side (the drone brakes over some distance)."""
    watchdog_s: float = 0.3
    telemetry_timeout_s: float = 0.5
    check_hz: float = 50.0
    params: QuadrotorParams = DEFAULT_PARAMS


@dataclass(frozen=True)
class SafetyEvent:
    """One intervention: local monotonic time (s), kind and a readable detail."""

    time_s: float
    kind: str
    """"watchdog", "resumed", "geofence", "stale_telemetry" or "emergency"."""
    detail: str


def clamp_input(
    u: np.ndarray, gimbal: np.ndarray | None, params: QuadrotorParams = DEFAULT_PARAMS
) -> np.ndarray:
    """u (6,) clipped to +-input_scale; a gimbal rate is zeroed where the gimbal angle (2,)
    (pitch down, yaw left; None: unknown) is at its range and the rate pushes further out."""
    scale = params.input_scale
    out = np.clip(np.nan_to_num(np.asarray(u, dtype=float)), -scale, scale)
    if gimbal is not None:
        ranges = (params.gimbal_pitch_range_rad, params.gimbal_yaw_range_rad)
        for index, angle, (low, high) in zip(
            (U_GIMBAL_PITCH_RATE, U_GIMBAL_YAW_RATE), gimbal, ranges, strict=True
        ):
            if (angle >= high and out[index] > 0) or (angle <= low and out[index] < 0):
                out[index] = 0.0
    return out


class SafeLink:
    """Safety wrapper with the `Link` interface; see the module docstring."""

    def __init__(self, link: Link, config: SafetyConfig = SafetyConfig(), dry_run: bool = False):
        self.link = link
        self.config = config
        self.dry_run = dry_run
        link.dry_run = link.dry_run or dry_run
        self.events: list[SafetyEvent] = []
        self._lock = threading.Lock()
        self._last_input_s: float | None = None
        self._watchdog_active = False
        self._latched: str | None = None
        self._controlling = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._monitor, name="safety", daemon=True)
        self._thread.start()

    @property
    def latched(self) -> str | None:
        """Why the drone is landing and inputs are ignored (None while flying normally)."""
        return self._latched

    def take_control(self) -> None:
        self.link.take_control()
        with self._lock:
            self._controlling = True
            self._last_input_s = time.monotonic()

    def send_input(self, u: np.ndarray) -> None:
        """Clamp and forward u (6,), unless a landing is latched."""
        if self._latched is not None:
            return
        telemetry = self.link.telemetry()
        u_safe = clamp_input(u, None if telemetry is None else telemetry.gimbal, self.config.params)
        if not np.array_equal(u_safe, np.asarray(u, dtype=float)):
            _LOG.debug("input clamped from %s to %s", u, u_safe)
        with self._lock:
            self._last_input_s = time.monotonic()
            resumed = self._watchdog_active
            self._watchdog_active = False
        if resumed:
            self._record("resumed", "fresh input after the watchdog")
        self.link.send_input(u_safe)

    def telemetry(self) -> DroneTelemetry | None:
        return self.link.telemetry()

    def status(self) -> LinkStatus:
        return self.link.status()

    def land(self) -> None:
        self.emergency_land("land requested")

    def emergency_land(self, reason: str) -> None:
        """Latch and ask the autopilot to land (once, however often it is called)."""
        with self._lock:
            if self._latched is not None:
                return
            self._latched = reason
        self._record("emergency", reason)
        self.link.land()

    def stop(self) -> None:
        """Stop the monitor, then the link (it lands if flying, disarms on the ground, closes)."""
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self.link.stop()

    def _record(self, kind: str, detail: str) -> None:
        event = SafetyEvent(time.monotonic(), kind, detail)
        self.events.append(event)
        _LOG.warning("safety: %s: %s", kind, detail)

    def _fence_breach(self, telemetry: DroneTelemetry) -> bool:
        fence, margin = self.config.fence, self.config.fence_margin_m
        low = np.asarray(fence.min_corner) + margin
        high = np.asarray(fence.max_corner) - margin
        return bool(np.any(telemetry.position < low) or np.any(telemetry.position > high))

    def _monitor(self) -> None:
        period = 1.0 / self.config.check_hz
        while not self._stop.wait(period):
            if not self._controlling or self._latched is not None:
                continue
            now = time.monotonic()
            telemetry = self.link.telemetry()
            if telemetry is None or now - telemetry.received_s > self.config.telemetry_timeout_s:
                self._latch("stale_telemetry", "no fresh telemetry while in control")
                continue
            if self._fence_breach(telemetry):
                position = np.round(telemetry.position, 2).tolist()
                self._latch("geofence", f"position {position} outside the fence")
                continue
            with self._lock:
                stalled = (
                    not self._watchdog_active and self._last_input_s is not None
                    and now - self._last_input_s > self.config.watchdog_s
                )
                if stalled:
                    self._watchdog_active = True
            if stalled:
                self._record("watchdog", f"no input for {self.config.watchdog_s} s: level hover")
                self.link.send_input(HOVER_INPUT)

    def _latch(self, kind: str, detail: str) -> None:
        with self._lock:
            if self._latched is not None:
                return
            self._latched = kind
        self._record(kind, detail)
        try:
            self.link.land()
        except Exception:  # the link may be gone: the autopilot's own failsafe takes over
            _LOG.exception("safety: land command failed")
