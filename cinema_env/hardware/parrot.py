"""Parrot ANAFI link through Olympe (optional: ``pip install parrot-olympe``, Linux x86_64).

The piloting command ``ardrone3.Piloting.PCMD(flag, roll, pitch, yaw, gaz, ...)`` takes signed
percentages of the drone's max settings (arsdk-xml ardrone3.xml): roll > 0 = tilt right (fly
right), pitch > 0 = nose towards the ground (fly forward), yaw > 0 = clockwise rotation, gaz > 0
= climb. Our normalised action is already a fraction of the same settings (`cinema_env.model`:
roll > 0 = right side down, pitch > 0 = nose down, yaw rate > 0 = counter-clockwise, vz > 0 =
up), so PCMD = 100 * (roll, pitch, -yaw rate, vz) once the drone's settings equal
`QuadrotorParams` (`ParrotLink.take_control` sets MaxTilt, MaxVerticalSpeed,
MaxRotationSpeed and the gimbal's max speed).

The gimbal takes ``gimbal.set_target(control_mode="velocity", ...)`` with ratios in [-1, 1] of
its max speed, in the drone's "relative" frame (FRD: pitch > 0 = up, yaw > 0 = right), so the
ratios are the negated normalised gimbal actions. The ANAFI's gimbal has no yaw axis: the gimbal
yaw action is dropped and the reported gimbal yaw is 0.

A zooming drone's zoom factor (`cinema_env.zoom`) goes out as
``camera.set_zoom_target(cam_id=0, control_mode="level", target=zoom)`` (`send_zoom`; the
ANAFI's zoom level is the factor, 1 = no zoom), when it changed.

Telemetry: ANAFI reports attitude (``AttitudeChanged``, rad, NED/FRD) and velocity
(``SpeedChanged``, NED) but no local position, so drone positions come from motion capture
through `ParrotLink.push_position` (a non-finite position is refused and counted). Olympe's
gimbal ``attitude`` state is a map keyed by gimbal id; the ANAFI's gimbal is id 0.

Olympe (``pip install "cinema-env[parrot]"``) pins protobuf 3.19.4, which the ``rl`` extra's
tensorboard cannot share a venv with, so it lives in a venv of its own (``quickstart.py
test-parrot`` builds ``.venv-parrot``). tests/test_hardware_olympe.py runs this module against
Olympe there: the commands are encoded by Olympe's ARSDK encoder, the drone's events are fed
into an `olympe.Drone`. Not tested against a drone or Parrot's Sphinx simulator.
"""

from __future__ import annotations

import collections
import importlib
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from cinema_env.hardware import frames
from cinema_env.hardware.camera_zoom import ZoomDeduplicator
from cinema_env.hardware.link import DroneTelemetry, Drop, LinkError, LinkStatus
from cinema_env.model import (
    DEFAULT_PARAMS,
    U_GIMBAL_PITCH_RATE,
    U_GIMBAL_YAW_RATE,
    U_PITCH,
    U_ROLL,
    U_VZ,
    U_YAW_RATE,
    QuadrotorParams,
    input_to_action,
)

_COMMAND_TIMEOUT_S = 10.0
GIMBAL_ID = 0
"""The ANAFI's one gimbal."""
CAMERA_ID = 0
"""The ANAFI's main camera (``camera`` feature cam_id)."""
ZOOM_LEVEL_QUANTUM = 0.001
"""A zoom level closer than this to the last one sent is not re-sent."""


@dataclass(frozen=True)
class PilotingCommand:
    """``PCMD`` arguments: flag and signed percentages in [-100, 100]."""

    flag: int
    roll: int
    pitch: int
    yaw: int
    gaz: int


def pcmd_from_action(action: np.ndarray) -> PilotingCommand:
    """PCMD of a normalised action (6,) (clipped to [-1, 1]); flag 1 (roll and pitch used)."""
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    percent = np.rint(100 * np.array([a[U_ROLL], a[U_PITCH], -a[U_YAW_RATE], a[U_VZ]])).astype(int)
    return PilotingCommand(1, *(int(p) for p in percent))


def gimbal_velocity_from_action(action: np.ndarray) -> tuple[float, float]:
    """``gimbal.set_target`` velocity ratios (pitch, yaw) in [-1, 1] of a normalised action."""
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    pitch, yaw = frames.gimbal_mavlink(float(a[U_GIMBAL_PITCH_RATE]), float(a[U_GIMBAL_YAW_RATE]))
    return pitch, yaw


def _import_olympe() -> Any:
    try:
        return importlib.import_module("olympe")
    except ImportError as error:
        raise ImportError(
            'ParrotLink needs Parrot\'s Olympe: pip install "cinema-env[parrot]" (parrot-olympe, '
            "Linux x86_64 wheels, in a venv without the rl extra; the PyPI name 'olympe' is an "
            "unrelated placeholder)"
        ) from error


class ParrotLink:
    """One ANAFI over Olympe; the same `Link` interface as `MavlinkLink`.

    `ip` is the drone's address (192.168.42.1 on its own Wi-Fi, 10.202.0.1 in Sphinx).
    A PCMD is sent on every `send_input` (Olympe's piloting thread repeats it at 25 Hz). In a
    dry run nothing is sent and the drone is not connected; every command is still built with
    Olympe's message classes and kept in `would_send`.
    """

    def __init__(
        self, ip: str, params: QuadrotorParams = DEFAULT_PARAMS, dry_run: bool = False,
        telemetry_timeout_s: float = 0.5,
    ) -> None:
        self.dry_run = dry_run
        self.params = params
        self.telemetry_timeout_s = telemetry_timeout_s
        self._olympe = _import_olympe()
        self._drone = self._olympe.Drone(ip)
        self._lock = threading.Lock()
        self._position: tuple[np.ndarray, float] | None = None
        self._flying = False
        self._closed = False
        self._dropped: collections.Counter[str] = collections.Counter()
        self._zoom_sent = ZoomDeduplicator(ZOOM_LEVEL_QUANTUM)
        self.would_send: list[Any] = []
        """Dry run: the Olympe command expectations the link would have sent, in order."""
        if not self.dry_run and not self._drone.connect():
            raise LinkError(f"Olympe could not connect to {ip}")

    def push_position(self, position: np.ndarray, stamp_s: float | None = None) -> bool:
        """The drone's mocap position (3,) (world ENU, m) at local monotonic `stamp_s`; False
        (and counted as `Drop.INVALID`) when it is not 3 finite numbers."""
        p = np.asarray(position, dtype=float)
        stamp = time.monotonic() if stamp_s is None else float(stamp_s)
        with self._lock:
            if p.shape != (3,) or not np.all(np.isfinite(p)) or not np.isfinite(stamp):
                self._dropped[Drop.INVALID.value] += 1
                return False
            self._position = (p.copy(), stamp)
        return True

    def _messages(self, path: str) -> Any:
        return importlib.import_module(f"olympe.messages.{path}")

    def take_control(self) -> None:
        """Apply the model's limits as the drone's settings, take off and start piloting."""
        settings = self._messages("ardrone3.PilotingSettings")
        speed = self._messages("ardrone3.SpeedSettings")
        piloting = self._messages("ardrone3.Piloting")
        gimbal = self._messages("gimbal")
        p = self.params
        rate_deg = float(np.degrees(p.max_gimbal_rate_rad_s))
        for message in (
            settings.MaxTilt(float(np.degrees(p.max_tilt_rad))),
            speed.MaxVerticalSpeed(p.max_vertical_speed_m_s),
            speed.MaxRotationSpeed(float(np.degrees(p.max_yaw_rate_rad_s))),
            gimbal.set_max_speed(gimbal_id=GIMBAL_ID, yaw=rate_deg, pitch=rate_deg, roll=rate_deg),
            piloting.TakeOff(),
        ):
            self._send(message)
        if not self.dry_run:
            self._drone.start_piloting()
        self._flying = True

    def send_input(self, u: np.ndarray) -> None:
        """PCMD and gimbal velocity of physical input u (6,); `ValueError` unless it is 6
        finite numbers."""
        value = np.asarray(u, dtype=float)
        if value.shape != (6,) or not np.all(np.isfinite(value)):
            raise ValueError(f"ParrotLink input must be 6 finite numbers, got {value.tolist()}")
        action = input_to_action(value, self.params)
        command = pcmd_from_action(action)
        pitch, _ = gimbal_velocity_from_action(action)
        gimbal = self._messages("gimbal")
        gimbal_target = gimbal.set_target(
            gimbal_id=GIMBAL_ID, control_mode="velocity", yaw_frame_of_reference="none", yaw=0.0,
            pitch_frame_of_reference="relative", pitch=pitch,
            roll_frame_of_reference="none", roll=0.0,
        )
        if self.dry_run:
            pcmd = self._messages("ardrone3.Piloting").PCMD(
                command.flag, command.roll, command.pitch, command.yaw, command.gaz, 0
            )
            self.would_send.extend([pcmd, gimbal_target])
            return
        self._drone.piloting(command.roll, command.pitch, command.yaw, command.gaz, 0.05)
        self._drone(gimbal_target)

    def send_zoom(self, zoom: float) -> None:
        """``camera.set_zoom_target`` to zoom level `zoom` (the zoom factor), when it differs
        from the last level sent; `ValueError` unless it is a finite number."""
        level = float(zoom)
        if not np.isfinite(level):
            raise ValueError(f"ParrotLink zoom must be a finite number, got {zoom!r}")
        if not self._zoom_sent.fresh(level):
            return
        message = self._messages("camera").set_zoom_target(
            cam_id=CAMERA_ID, control_mode="level", target=level
        )
        if self.dry_run:
            self.would_send.append(message)
            return
        self._drone(message)

    def telemetry(self) -> DroneTelemetry | None:
        """Mocap position, Olympe's speed and attitude states converted to ENU/FLU; None before
        all have arrived, or while any of them is not finite."""
        state = self._messages("ardrone3.PilotingState")
        gimbal = self._messages("gimbal")
        with self._lock:
            if self._position is None:
                return None
            position, stamp = self._position
        try:
            speed = self._drone.get_state(state.SpeedChanged)
            attitude = self._drone.get_state(state.AttitudeChanged)
            pitch_up = self._drone.get_state(gimbal.attitude)[GIMBAL_ID]["pitch_relative"]
        except (KeyError, ValueError):  # Olympe: "state is uninitialized" before the event
            return None
        velocity = frames.enu_ned([speed["speedX"], speed["speedY"], speed["speedZ"]])
        euler = frames.euler_enu_ned(attitude["roll"], attitude["pitch"], attitude["yaw"])
        gimbal_pitch, _ = frames.gimbal_mavlink(float(np.radians(pitch_up)), 0.0)
        gimbal_angles = np.array([gimbal_pitch, 0.0])
        telemetry = DroneTelemetry(position, velocity, np.array(euler), gimbal_angles, stamp)
        return telemetry if telemetry.is_finite() else None

    def status(self) -> LinkStatus:
        connected = self.dry_run or bool(self._drone.connected)
        with self._lock:
            dropped = dict(self._dropped)
        return LinkStatus(connected, self._flying, self._flying, False, not self._flying, dropped)

    def land(self) -> None:
        self._send(self._messages("ardrone3.Piloting").Landing())
        self._flying = False

    def stop(self) -> None:
        """Land if flying, stop piloting, disconnect; release Olympe's threads."""
        if self._closed:
            return
        self._closed = True
        if self._flying:
            self.land()
        if not self.dry_run:
            self._drone.stop_piloting()
            self._drone.disconnect()
        self._drone.destroy()

    def _send(self, message: Any) -> None:
        if self.dry_run:
            self.would_send.append(message)
            return
        if not self._drone(message).wait(_COMMAND_TIMEOUT_S).success():
            raise LinkError(f"Parrot command {message} failed")

