"""What a runner needs from a drone link: the `Link` protocol and its telemetry and status.

A link carries the physical input u (6,) of `cinema_env.model` (vz m/s up, roll and pitch
commands rad, yaw rate rad/s counter-clockwise, gimbal pitch rate rad/s down, gimbal yaw rate
rad/s left) to one drone, and brings back that drone's state in the project's frames (world
ENU, body FLU). Protocol details (MAVLink, Parrot ARSDK) stay inside each link.
"""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass(frozen=True)
class DroneTelemetry(DroneState):
    """A `DroneState` with the local monotonic time (s) at which its oldest part arrived."""

    received_s: float = 0.0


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
    ignored_packets: int
    """Undecodable, corrupted, foreign, duplicate or out-of-order packets dropped so far."""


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
