"""The simulated vehicle of `vehicle_sim`: its state machine (disarmed, control mode, land mode,
position hold), failsafes and physics (the project's model, world ENU, model units).

In the control mode it flies the latest setpoint: roll and pitch commands; yaw rate =
``body_yaw_rate`` + `YAW_GAIN_PER_S` times the error to the setpoint's yaw; climb rate from
thrust, the inverse of the link's map (PX4: vertical acceleration g (thrust cos roll cos pitch /
hover - 1); ArduPilot: the climb-rate encoding); gimbal rates clamped to the gimbal's range.
No setpoint for `SETPOINT_LOSS_S`, or no link heartbeat for `HEARTBEAT_LOSS_S`: it lands. Land
mode holds the x-y where landing began, descends at `Vehicle.land_speed_m_s` and disarms
`AUTO_DISARM_S` after touchdown; any other armed mode holds position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cinema_env.hardware import frames
from cinema_env.hardware.autopilot import AutopilotFlavor, ThrustMap
from cinema_env.model import (
    DEFAULT_PARAMS,
    GIMBAL_PITCH,
    GIMBAL_YAW,
    GRAVITY_M_S2,
    INPUT_DIM,
    PITCH,
    PZ,
    ROLL,
    VX,
    VY,
    YAW,
    discrete_step,
)

SETPOINT_LOSS_S = 0.5
"""PX4 COM_OF_LOSS_T default: offboard setpoints missing this long trigger the failsafe."""
HEARTBEAT_LOSS_S = 3.0
"""Link heartbeats missing this long (while armed in the control mode) trigger landing."""
AUTO_DISARM_S = 0.5
YAW_GAIN_PER_S = 2.8
"""PX4 MC_YAW_P default."""
HOLD_POSITION_GAIN_PER_S = 1.0
HOLD_VELOCITY_GAIN_PER_S = 2.0
MAX_SUBSTEP_S = 0.02


@dataclass
class Setpoint:
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    thrust: float = 0.5
    received_s: float = -math.inf


@dataclass
class Vehicle:
    """The simulated vehicle's state machine and physics (world ENU, model units)."""

    flavor: AutopilotFlavor
    x: np.ndarray
    thrust_map: ThrustMap = field(default_factory=ThrustMap)
    land_speed_m_s: float = 1.0
    vz: float = 0.0
    armed: bool = False
    mode: int = 0
    setpoint: Setpoint = field(default_factory=Setpoint)
    gimbal_rates: np.ndarray = field(default_factory=lambda: np.zeros(2))
    hold_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    touchdown_s: float | None = None
    link_heartbeat_s: float = math.inf
    """Time of the link's last heartbeat; inf before the first (no link to lose yet)."""
    events: list[str] = field(default_factory=list)
    origin_s: float = 0.0
    """Monotonic time (s) of the simulator's start; event labels count from it."""

    @property
    def on_ground(self) -> bool:
        return not self.armed or self.x[PZ] <= 1e-3

    def set_mode(self, mode: int, now: float, reason: str) -> None:
        if mode != self.mode:
            self.events.append(f"{now - self.origin_s:.2f}s mode {mode} ({reason})")
        self.mode = mode
        self.hold_xy = self.x[:2].copy()

    def step(self, now: float, dt: float) -> None:
        """Advance `dt` seconds at wall time `now`."""
        if not self.armed:
            return
        self.failsafe(now)
        control, land = self.flavor.control_mode.custom_mode, self.flavor.land_mode.custom_mode
        u = np.zeros(INPUT_DIM)
        if self.mode == control:
            sp = self.setpoint
            u[1], u[2] = sp.roll, sp.pitch
            u[3] = sp.yaw_rate + YAW_GAIN_PER_S * frames.wrap_angle(sp.yaw - self.x[YAW])
            if self.flavor.thrust_is_climb_rate:
                self.vz = self.thrust_map.ardupilot_climb_rate(sp.thrust)
            else:
                accel = self.thrust_map.vertical_acceleration(
                    sp.thrust, self.x[ROLL], self.x[PITCH]
                )
                self.vz += accel * dt
            u[4:6] = self.gimbal_rates
        else:
            u[1], u[2] = self._hold_attitude()
            self.vz = -self.land_speed_m_s if self.mode == land else 0.0
        u[0] = self.vz
        x = np.asarray(discrete_step(self.x, u, dt))
        low, high = DEFAULT_PARAMS.gimbal_pitch_range_rad, DEFAULT_PARAMS.gimbal_yaw_range_rad
        x[GIMBAL_PITCH] = np.clip(x[GIMBAL_PITCH], *low)
        x[GIMBAL_YAW] = np.clip(x[GIMBAL_YAW], *high)
        if x[PZ] <= 0.0:
            x[PZ], x[VX], x[VY], self.vz = 0.0, 0.0, 0.0, 0.0
            self.touchdown_s = now if self.touchdown_s is None else self.touchdown_s
            if now - self.touchdown_s >= AUTO_DISARM_S:
                self.armed = False
                self.events.append(f"{now - self.origin_s:.2f}s landed, disarmed")
        self.x = x

    @property
    def in_control_mode(self) -> bool:
        """Armed and in the mode that flies the link's setpoints."""
        return self.armed and self.mode == self.flavor.control_mode.custom_mode

    def failsafe(self, now: float) -> None:
        """Land when the setpoints or the link's heartbeat stopped (wall time `now`, s)."""
        if self.in_control_mode and (
            now - self.setpoint.received_s > SETPOINT_LOSS_S
            or now - self.link_heartbeat_s > HEARTBEAT_LOSS_S
        ):
            self.set_mode(self.flavor.land_mode.custom_mode, now, "link or setpoint loss failsafe")

    def _hold_attitude(self) -> tuple[float, float]:
        """Roll and pitch commands (rad) that hold `hold_xy`: a position and a velocity P-law."""
        v_ref = HOLD_POSITION_GAIN_PER_S * (self.hold_xy - self.x[:2])
        accel = HOLD_VELOCITY_GAIN_PER_S * (v_ref - self.x[VX:VY + 1])
        c, s = math.cos(self.x[YAW]), math.sin(self.x[YAW])
        forward, left = c * accel[0] + s * accel[1], -s * accel[0] + c * accel[1]
        tilt = DEFAULT_PARAMS.max_tilt_rad
        roll = float(np.clip(math.atan(-left / GRAVITY_M_S2), -tilt, tilt))
        pitch = float(np.clip(math.atan(forward / GRAVITY_M_S2), -tilt, tilt))
        return roll, pitch
