"""What a runner needs from a drone link: the `Link` protocol and its telemetry and status.

A link carries the physical input u (6,) of `cinema_env.model` (vz m/s up, roll and pitch
commands rad, yaw rate rad/s counter-clockwise, gimbal pitch rate rad/s down, gimbal yaw rate
rad/s left) to one drone, and brings back that drone's state in the project's frames (world
ENU, body FLU). Protocol details (MAVLink, Parrot ARSDK) stay inside each link.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np


class LinkError(RuntimeError):
    """The vehicle did not do what the link asked (no heartbeat, command refused, no ack)."""


class LinkLostError(LinkError):
    """The vehicle's heartbeat or telemetry stopped arriving."""


@dataclass(frozen=True)
class DroneState:
    """One drone's state as the observation needs it (world ENU, body FLU, SI units)."""

    position: np.ndarray
    """(3,) m."""
    velocity: np.ndarray
    """(3,) m/s."""
    attitude: np.ndarray
    """(3,) roll, pitch, yaw (rad); positive pitch = nose down."""
    gimbal: np.ndarray
    """(2,) gimbal pitch (down positive) and yaw (left of the nose positive), rad."""

    def model_state(self) -> np.ndarray:
        """The model's state x (10,) of `cinema_env.model` (vz is not part of it)."""
        return np.concatenate([self.position, self.velocity[:2], self.attitude, self.gimbal])

    def is_finite(self) -> bool:
        """True when every position, velocity, attitude and gimbal value is a finite number."""
        parts = (self.position, self.velocity, self.attitude, self.gimbal)
        return all(bool(np.all(np.isfinite(np.asarray(p, dtype=float)))) for p in parts)


@dataclass(frozen=True)
class DroneTelemetry(DroneState):
    """A `DroneState` with the local monotonic time (s) at which its oldest part arrived."""

    received_s: float = 0.0


class Drop(StrEnum):
    """Why a link dropped a received packet (the keys of `LinkStatus.dropped`)."""

    UNDECODABLE = "undecodable"
    """Bytes that do not parse as a message, or a bad checksum."""
    BAD_SIGNATURE = "bad_signature"
    """Signing is on and the packet is unsigned, signed with another key, or replayed."""
    FOREIGN = "foreign"
    """Not from the vehicle the link locked on to (another system id or source address), or
    anything before the lock."""
    OTHER_COMPONENT = "other_component"
    """From the locked vehicle's address and system, but a component the link does not read
    (e.g. a camera's heartbeat), or a second gimbal."""
    REPEATED = "repeated"
    """A sequence number not ahead of the sender's last one."""
    STALE = "stale"
    """Telemetry not newer than the last of its kind."""
    INVALID = "invalid"
    """Telemetry with a non-finite or degenerate value (NaN or inf position, attitude or yaw,
    an attitude angle beyond 2 pi, a zero or non-unit quaternion)."""


@dataclass(frozen=True)
class LinkStatus:
    """Health and flight state of a link."""

    connected: bool
    """A vehicle heartbeat arrived within the link's timeout."""
    armed: bool
    in_control: bool
    """Armed and in the mode that accepts this link's setpoints (PX4 OFFBOARD, ArduPilot
    GUIDED_NOGPS)."""
    landing: bool
    """In the autopilot's landing mode."""
    on_ground: bool
    dropped: Mapping[str, int] = field(default_factory=dict)
    """Packets (or measurements) dropped so far, by `Drop` reason."""

    @property
    def ignored_packets(self) -> int:
        """All packets dropped so far, whatever the reason."""
        return sum(self.dropped.values())


class Link(Protocol):
    """One drone, seen by a runner. Implementations: `MavlinkLink`, `ParrotLink`, `SafeLink`."""

    dry_run: bool
    """When True the link transmits nothing to the vehicle (and only logs what it would)."""

    def take_control(self) -> None:
        """Arm and enter the mode that accepts setpoints; raise `LinkError` if refused."""
        ...

    def send_input(self, u: np.ndarray) -> None:
        """Set the physical input (6,) that the link streams from now on."""
        ...

    def telemetry(self) -> DroneTelemetry | None:
        """The latest complete state, or None before one has arrived."""
        ...

    def status(self) -> LinkStatus:
        """Health and flight state now."""
        ...

    def land(self) -> None:
        """Ask the autopilot to land where it is (it brakes, holds x-y and descends)."""
        ...

    def stop(self) -> None:
        """End of flight: land if this link is flying the drone, disarm once on the ground,
        close the connection. Safe to call twice."""
        ...


class ZoomingLink(Link, Protocol):
    """A `Link` to a drone whose camera zooms (`cinema_env.zoom`)."""

    def send_zoom(self, zoom: float) -> None:
        """Set the camera's zoom factor (1: widest); only a changed level goes out."""
        ...
