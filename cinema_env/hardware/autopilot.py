"""What differs between autopilots for the MAVLink link: flight modes and the thrust field.

`PX4` flies SET_ATTITUDE_TARGET in OFFBOARD and reads ``thrust`` as collective thrust;
`ARDUPILOT` flies it in GUIDED_NOGPS and reads ``thrust`` as a climb rate. `ThrustMap` converts
a climb-rate command (m/s, up) into either, and back (the vehicle side, for the simulator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from cinema_env.model import GRAVITY_M_S2


@dataclass(frozen=True)
class FlightMode:
    """An autopilot mode: HEARTBEAT ``custom_mode`` and MAV_CMD_DO_SET_MODE param2, param3."""

    name: str
    custom_mode: int
    set_mode_params: tuple[float, float]


@dataclass(frozen=True)
class AutopilotFlavor:
    """What differs between autopilots for this link."""

    name: str
    mav_autopilot: int
    control_mode: FlightMode
    """The mode that flies SET_ATTITUDE_TARGET."""
    land_mode: FlightMode
    """The mode MAV_CMD_NAV_LAND puts the vehicle in."""
    thrust_is_climb_rate: bool
    """ArduPilot (default GUID_OPTIONS) reads SET_ATTITUDE_TARGET.thrust as a climb rate."""


def _px4_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h)."""
    return (main << 16) | (sub << 24)


PX4 = AutopilotFlavor(
    "px4", mavlink.MAV_AUTOPILOT_PX4,
    FlightMode("OFFBOARD", _px4_mode(6), (6.0, 0.0)),
    FlightMode("AUTO.LAND", _px4_mode(4, 6), (4.0, 6.0)),
    thrust_is_climb_rate=False,
)
ARDUPILOT = AutopilotFlavor(
    "ardupilot", mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    FlightMode("GUIDED_NOGPS", 20, (20.0, 0.0)),
    FlightMode("LAND", 9, (9.0, 0.0)),
    thrust_is_climb_rate=True,
)
FLAVORS = {f.name: f for f in (PX4, ARDUPILOT)}


@dataclass(frozen=True)
class ThrustMap:
    """Climb rate (m/s, up) <-> SET_ATTITUDE_TARGET.thrust (0..1)."""

    hover_thrust: float = 0.5
    """PX4 MPC_THR_HOVER: collective thrust that holds altitude when level."""
    gain_per_m_s: float = 0.2
    """Thrust per m/s of climb-rate error. With the vehicle's vertical acceleration
    g (thrust cos(roll) cos(pitch) / hover_thrust - 1) the climb rate follows its command as a
    first-order lag of time constant hover_thrust / (g gain) = 0.25 s by default."""
    thrust_range: tuple[float, float] = (0.05, 0.9)
    """PX4 thrust is clamped into this range (never 0: the attitude loop needs thrust)."""
    ardupilot_speed_up_m_s: float = 2.5
    ardupilot_speed_down_m_s: float = 1.5
    """ArduPilot WPNAV_SPEED_UP / WPNAV_SPEED_DN: the climb rates that thrust 1 and 0 mean."""

    def px4_thrust(self, vz_cmd: float, vz: float, roll: float, pitch: float) -> float:
        """PX4 thrust for climb-rate command `vz_cmd` at measured climb rate `vz` (m/s) and
        attitude (rad): P-law around hover, tilt-compensated, clamped."""
        tilt = max(math.cos(roll) * math.cos(pitch), 0.5)
        thrust = (self.hover_thrust + self.gain_per_m_s * (vz_cmd - vz)) / tilt
        return float(np.clip(thrust, *self.thrust_range))

    def vertical_acceleration(self, thrust: float, roll: float, pitch: float) -> float:
        """The vehicle side: vertical acceleration (m/s^2, up) of a collective thrust."""
        return GRAVITY_M_S2 * (thrust * math.cos(roll) * math.cos(pitch) / self.hover_thrust - 1)

    def ardupilot_thrust(self, vz_cmd: float) -> float:
        """ArduPilot's climb-rate encoding of `vz_cmd` (m/s): 0.5 holds altitude."""
        speed = self.ardupilot_speed_up_m_s if vz_cmd > 0 else self.ardupilot_speed_down_m_s
        return float(np.clip(0.5 + vz_cmd / (2 * speed), 0.0, 1.0))

    def ardupilot_climb_rate(self, thrust: float) -> float:
        """The vehicle side (ArduPilot GCS_Mavlink.cpp): climb rate (m/s) of a thrust field."""
        thrust = float(np.clip(thrust, 0.0, 1.0))
        speed = self.ardupilot_speed_up_m_s if thrust > 0.5 else self.ardupilot_speed_down_m_s
        return (thrust - 0.5) * 2 * speed
