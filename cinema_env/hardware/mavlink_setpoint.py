"""What a physical input u becomes in the setpoints a `MavlinkLink` streams.

SET_ATTITUDE_TARGET: the attitude quaternion (NED, w x y z) of u's roll and pitch commands and
a yaw setpoint integrated from u's yaw rate, kept within a lead of the measured yaw
(`next_yaw_setpoint`); the yaw rate as ``body_yaw_rate`` feed-forward (FRD, rad/s); a
collective ``thrust``: PX4 takes thrust, which `ThrustMap.px4_thrust` computes from u's climb
rate with a P-law around the hover thrust, divided by cos(roll) cos(pitch); ArduPilot reads
the same field as a climb rate (0.5 = hold, `ThrustMap.ardupilot_thrust`).
GIMBAL_MANAGER_SET_PITCHYAW: the gimbal's pitch and yaw rates in MAVLink's convention (rad/s,
yaw in the vehicle frame). u is in the model's units (`cinema_env.model`); telemetry world ENU
/ body FLU (`cinema_env.hardware.frames` converts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cinema_env.hardware import frames
from cinema_env.hardware.autopilot import AutopilotFlavor, ThrustMap
from cinema_env.hardware.link import DroneTelemetry
from cinema_env.model import (
    U_GIMBAL_PITCH_RATE,
    U_GIMBAL_YAW_RATE,
    U_PITCH,
    U_ROLL,
    U_VZ,
    U_YAW_RATE,
)


@dataclass(frozen=True)
class Setpoint:
    """One control period's setpoint fields: quaternion (4,) NED w x y z, body_yaw_rate (FRD,
    rad/s), thrust (PX4: normalised thrust; ArduPilot: climb rate, 0.5 hold), and the gimbal's
    pitch and yaw rates (rad/s, MAVLink's convention)."""

    quaternion: np.ndarray
    body_yaw_rate: float
    thrust: float
    gimbal_pitch_rate: float
    gimbal_yaw_rate: float


def next_yaw_setpoint(yaw_setpoint: float, yaw_rate: float, dt_s: float, yaw: float,
                      lead_max_rad: float) -> float:
    """The yaw setpoint (rad) `dt_s` later at `yaw_rate` (rad/s), kept within `lead_max_rad` of
    the measured `yaw`; a non-finite setpoint starts from `yaw`."""
    if not math.isfinite(yaw_setpoint):
        yaw_setpoint = yaw
    error = frames.wrap_angle(yaw_setpoint + yaw_rate * dt_s - yaw)
    return yaw + float(np.clip(error, -lead_max_rad, lead_max_rad))


def setpoint(u: np.ndarray, telemetry: DroneTelemetry, yaw_setpoint: float,
             flavor: AutopilotFlavor, thrust_map: ThrustMap) -> Setpoint:
    """The setpoint of input u (6,) at the yaw setpoint (rad), from the latest telemetry."""
    roll_cmd, pitch_cmd = float(u[U_ROLL]), float(u[U_PITCH])
    if flavor.thrust_is_climb_rate:
        thrust = thrust_map.ardupilot_thrust(float(u[U_VZ]))
    else:
        roll, pitch = float(telemetry.attitude[0]), float(telemetry.attitude[1])
        vz = float(telemetry.velocity[2])
        thrust = thrust_map.px4_thrust(float(u[U_VZ]), vz, roll, pitch)
    body_rates = frames.flu_frd([0.0, 0.0, float(u[U_YAW_RATE])])
    pitch_rate, yaw_rate = frames.gimbal_mavlink(
        float(u[U_GIMBAL_PITCH_RATE]), float(u[U_GIMBAL_YAW_RATE])
    )
    return Setpoint(
        frames.attitude_quaternion_ned(roll_cmd, pitch_cmd, yaw_setpoint),
        float(body_rates[2]), thrust, pitch_rate, yaw_rate,
    )
