"""`SafeLink`: the safety layer every flight goes through, around any `Link`.

- Limits: each input is clamped to the model's box (+-`QuadrotorParams.input_scale`) and
  gimbal rates that push past the gimbal's range (or where the gimbal angle is not finite) are
  zeroed, before the link sees them; an input with a non-finite value is replaced by the level
  hover input (an "invalid_input" event).
- Watchdog: no fresh `send_input` for `SafetyConfig.watchdog_s` while in control -> the level
  hover input (zero climb rate, level attitude, no yaw or gimbal rate); fresh inputs resume.
- Geofence: telemetry outside the fence box (less `fence_margin_m`) -> the autopilot lands
  (it brakes, holds x-y and descends); later inputs are ignored (latched). A non-finite
  position is outside every fence.
- Stale telemetry while in control (older than `telemetry_timeout_s`, or with a non-finite
  arrival time) -> land, latched; telemetry with any non-finite value -> land, latched
  ("invalid_telemetry").
- `emergency_land(reason)`: e.g. the MPCC's alarm; latched as well.
- Dry run: the wrapped link transmits nothing (MAVLink: not even heartbeats) and only logs.

A monitor thread at `check_hz` runs the watchdog, geofence and staleness checks, so they act
even while the policy is stuck in a solve. Every intervention is logged and kept in `events`.
"""

from __future__ import annotations

import logging
import math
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

    def __post_init__(self) -> None:
        for name in ("watchdog_s", "telemetry_timeout_s", "check_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SafetyConfig.{name} must be finite and > 0, got {value!r}")
        margin = self.fence_margin_m
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"SafetyConfig.fence_margin_m must be finite and >= 0, got {margin!r}")
        low, high = fence_box(self.fence, margin)
        if not np.all(low < high):
            raise ValueError(
                f"SafetyConfig.fence_margin_m = {margin} m leaves no room inside the fence "
                f"{list(self.fence.min_corner)} .. {list(self.fence.max_corner)}"
            )


@dataclass(frozen=True)
class SafetyEvent:
    """One intervention: local monotonic time (s), kind and a readable detail."""

    time_s: float
    kind: str
    """"watchdog", "resumed", "invalid_input", "geofence", "stale_telemetry",
    "invalid_telemetry" or "emergency"."""
    detail: str


def fence_box(fence: FlightVolume, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The fence's (low, high) corners (3,) each (world ENU, m), shrunk by `margin_m`."""
    low = np.asarray(fence.min_corner, dtype=float) + margin_m
    high = np.asarray(fence.max_corner, dtype=float) - margin_m
    return low, high


def outside_fence(position: np.ndarray, fence: FlightVolume, margin_m: float) -> bool:
    """True unless every coordinate of `position` (3,) is finite and inside the shrunk fence
    (so NaN and inf are breaches)."""
    low, high = fence_box(fence, margin_m)
    p = np.asarray(position, dtype=float)
    inside = np.isfinite(p) & (p >= low) & (p <= high)
    return not bool(np.all(inside))


def telemetry_fault(
    telemetry: DroneTelemetry | None, now_s: float, config: SafetyConfig
) -> tuple[str, str] | None:
    """(kind, detail) of what is wrong with telemetry at local monotonic time `now_s`: missing
    or stale ("stale_telemetry"), a non-finite value ("invalid_telemetry"), outside the fence
    ("geofence"); None when it is fine."""
    if telemetry is None or not now_s - telemetry.received_s <= config.telemetry_timeout_s:
        return "stale_telemetry", "no fresh telemetry while in control"
    if not telemetry.is_finite():
        return "invalid_telemetry", f"non-finite telemetry {telemetry.model_state().tolist()}"
    if outside_fence(telemetry.position, config.fence, config.fence_margin_m):
        position = np.round(telemetry.position, 2).tolist()
        return "geofence", f"position {position} outside the fence"
    return None


def clamp_input(
    u: np.ndarray, gimbal: np.ndarray | None, params: QuadrotorParams = DEFAULT_PARAMS
) -> np.ndarray:
    """u (6,) clipped to +-input_scale (the hover input when any value is not finite); a gimbal
    rate is zeroed where the gimbal angle (2,) (pitch down, yaw left; None: unknown) is at its
    range and the rate pushes further out, or where the angle is not finite."""
    scale = params.input_scale
    value = np.asarray(u, dtype=float)
    if value.shape != (INPUT_DIM,) or not np.all(np.isfinite(value)):
        return HOVER_INPUT.copy()
    out = np.clip(value, -scale, scale)
    if gimbal is not None:
        ranges = (params.gimbal_pitch_range_rad, params.gimbal_yaw_range_rad)
        for index, angle, (low, high) in zip(
            (U_GIMBAL_PITCH_RATE, U_GIMBAL_YAW_RATE), gimbal, ranges, strict=True
        ):
            pushing_out = (angle >= high and out[index] > 0) or (angle <= low and out[index] < 0)
            if pushing_out or not math.isfinite(angle):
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
        value = np.asarray(u, dtype=float)
        if value.shape != (INPUT_DIM,) or not np.all(np.isfinite(value)):
            self._record("invalid_input", f"input {value.tolist()} is not 6 finite numbers: hover")
        elif not np.array_equal(u_safe, value):
            _LOG.debug("input clamped from %s to %s", u, u_safe)
        with self._lock:
            self._last_input_s = time.monotonic()
            resumed = self._watchdog_active
            self._watchdog_active = False
        if resumed:
            self._record("resumed", "fresh input after the watchdog")
        self.link.send_input(u_safe)

    def send_zoom(self, zoom: float) -> None:
        """Forward the camera's zoom factor (a `link.ZoomingLink`), unless a landing is
        latched or the wrapped link cannot zoom."""
        send = getattr(self.link, "send_zoom", None)
        if self._latched is None and send is not None:
            send(zoom)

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

    def _monitor(self) -> None:
        period = 1.0 / self.config.check_hz
        while not self._stop.wait(period):
            if not self._controlling or self._latched is not None:
                continue
            now = time.monotonic()
            fault = telemetry_fault(self.link.telemetry(), now, self.config)
            if fault is not None:
                self._latch(*fault)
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
