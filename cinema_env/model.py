"""Bebop-2-like camera quadrotor: parameters, limits, the paper's model and the action mapping.

Frames: world ENU (x east, y north, z up), body FLU (x forward, y left, z up); metres, seconds,
radians. Sign conventions (docs/math.md): positive pitch = nose down = forward acceleration,
positive roll = right side down = acceleration to the right (-y body), positive gimbal pitch =
camera looking down.

State ``x`` (10,) = ``[px, py, pz, vx, vy, roll, pitch, yaw, gimbal_pitch, gimbal_yaw]``
(position in world, horizontal velocity in world, Euler angles, gimbal angles relative to yaw).
Physical input ``u`` (6,) = ``[vz, roll_cmd, pitch_cmd, yaw_rate, gimbal_pitch_rate,
gimbal_yaw_rate]``. The normalised action ``a`` (6,) in [-1, 1]^6 maps linearly onto ``u``
through `QuadrotorParams.input_scale`; that mapping lives here and nowhere else.

Everything is written once over CasADi operations (`cinema_env.symbolic.dual`) and accepts
numpy arrays or CasADi symbols alike.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from cinema_env.symbolic import dual, is_symbolic

GRAVITY_M_S2 = 9.81

STATE_DIM = 10
INPUT_DIM = 6
STATE_NAMES = (
    "px", "py", "pz", "vx", "vy", "roll", "pitch", "yaw", "gimbal_pitch", "gimbal_yaw",
)
INPUT_NAMES = (
    "vz", "roll_cmd", "pitch_cmd", "yaw_rate", "gimbal_pitch_rate", "gimbal_yaw_rate",
)
PX, PY, PZ, VX, VY, ROLL, PITCH, YAW, GIMBAL_PITCH, GIMBAL_YAW = range(STATE_DIM)
U_VZ, U_ROLL, U_PITCH, U_YAW_RATE, U_GIMBAL_PITCH_RATE, U_GIMBAL_YAW_RATE = range(INPUT_DIM)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters and limits of a Parrot-Bebop-2-like camera drone (SI units).

    Limits are the piloting settings a Bebop 2 accepts through Parrot's ARSDK3
    (``ardrone3.PilotingSettings`` / ``SpeedSettings``) and its stabilised-crop camera
    (``ardrone3.Camera.OrientationV2``), set to values suitable for filming near people.
    """

    mass_kg: float = 0.500
    """Parrot spec sheet: 500 g with battery."""
    body_half_extents_m: tuple[float, float, float] = (0.165, 0.19, 0.045)
    """Parrot spec sheet: 33 x 38 x 8.9 cm (length x width x height), halved; x forward."""
    inertia_kg_m2: tuple[float, float, float] = (2.23e-3, 2.99e-3, 4.80e-3)
    """Principal inertia (xx, yy, zz); box-model estimate of the airframe with battery."""
    arm_length_m: float = 0.12
    """Rotor centre to body centre (spec-sheet footprint, 45-degree X layout)."""
    bounding_radius_m: float = 0.25
    """Sphere enclosing the airframe and propellers; used by visibility and avoidance."""
    drag_per_s: float = 0.43
    """Low-speed linear drag C. Parrot quotes 16 m/s top speed at the SDK's 35-degree max
    tilt; g tan(35 deg) / 16 m/s = 0.43 1/s."""
    attitude_rate_per_s: float = 5.0
    """tau_a of docs/math.md (1/s): roll and pitch follow their command as a first-order lag with
    time constant 1/tau_a = 0.2 s, the order of Bebop 2 step responses."""
    max_tilt_rad: float = math.radians(20.0)
    """PilotingSettings.MaxTilt: SDK range 5-35 degrees; 20 degrees for filming."""
    max_vertical_speed_m_s: float = 1.0
    """SpeedSettings.MaxVerticalSpeed: SDK range 0.5-6 m/s; SDK default 1 m/s."""
    max_yaw_rate_rad_s: float = math.radians(100.0)
    """SpeedSettings.MaxRotationSpeed: SDK range 10-200 deg/s; 100 deg/s."""
    gimbal_pitch_range_rad: tuple[float, float] = (math.radians(-17.0), math.radians(83.0))
    """Camera.OrientationV2 tilt range of the Bebop 2 crop: -83 (down) to +17 (up) degrees in
    Parrot's sign; here positive = down, so [-17, 83] degrees."""
    gimbal_yaw_range_rad: tuple[float, float] = (math.radians(-35.0), math.radians(35.0))
    """Camera.OrientationV2 pan range of the Bebop 2 crop: -35 to +35 degrees."""
    max_gimbal_rate_rad_s: float = math.radians(45.0)
    """Camera.Velocity limit of the software gimbal (deg/s), pitch and yaw alike."""
    max_horizontal_speed_m_s: float = 4.0
    """Planner state bound on |vx|, |vy| for indoor filming (not a firmware limit)."""
    max_thrust_to_weight: float = 2.0
    """Total rotor thrust at saturation over weight; Bebop 2 climbs and brakes hard near 2."""
    rotor_time_constant_s: float = 0.03
    """First-order lag of each rotor's thrust (small brushless motors and 6-inch props)."""
    yaw_torque_per_thrust_m: float = 0.016
    """Reaction torque per newton of rotor thrust (drag-to-thrust ratio of the propellers)."""

    @functools.cached_property
    def input_scale(self) -> np.ndarray:
        """Physical input per unit of normalised action, shape (6,) (read-only, made once)."""
        scale = np.array(
            [
                self.max_vertical_speed_m_s,
                self.max_tilt_rad,
                self.max_tilt_rad,
                self.max_yaw_rate_rad_s,
                self.max_gimbal_rate_rad_s,
                self.max_gimbal_rate_rad_s,
            ]
        )
        scale.setflags(write=False)
        return scale

    @property
    def state_lower(self) -> np.ndarray:
        """Planner box on the state, shape (10,); position and yaw unbounded."""
        inf = np.inf
        v = self.max_horizontal_speed_m_s
        return np.array(
            [
                -inf, -inf, -inf, -v, -v, -self.max_tilt_rad, -self.max_tilt_rad, -inf,
                self.gimbal_pitch_range_rad[0], self.gimbal_yaw_range_rad[0],
            ]
        )

    @property
    def state_upper(self) -> np.ndarray:
        """Planner box on the state, shape (10,)."""
        inf = np.inf
        v = self.max_horizontal_speed_m_s
        return np.array(
            [
                inf, inf, inf, v, v, self.max_tilt_rad, self.max_tilt_rad, inf,
                self.gimbal_pitch_range_rad[1], self.gimbal_yaw_range_rad[1],
            ]
        )


DEFAULT_PARAMS = QuadrotorParams()


def action_to_input(action: Any, params: QuadrotorParams = DEFAULT_PARAMS) -> Any:
    """Physical input u of a normalised action a in [-1, 1]^6 (no clipping).

    Works on one action (6,), on a batch (n, 6) of numpy rows, and on CasADi symbols (6,).
    """
    if is_symbolic(action):
        return action * ca.DM(params.input_scale)
    return np.asarray(action, dtype=float) * params.input_scale


def input_to_action(u: Any, params: QuadrotorParams = DEFAULT_PARAMS) -> Any:
    """Normalised action a of a physical input u (no clipping); shapes as `action_to_input`."""
    if is_symbolic(u):
        return u / ca.DM(params.input_scale)
    return np.asarray(u, dtype=float) / params.input_scale


def clip_action(action: np.ndarray) -> np.ndarray:
    """The action clipped to the admissible box [-1, 1]^6."""
    return np.clip(np.asarray(action, dtype=float), -1.0, 1.0)


@dual
def dynamics(x: ca.SX, u: ca.SX, params: QuadrotorParams = DEFAULT_PARAMS) -> ca.SX:
    """Continuous-time model of docs/math.md: dx/dt (10,) for state x (10,), physical input u (6,).

    p_z' = v_z;  [vx, vy]' = R(yaw) g [tan pitch, -tan roll] - C [vx, vy];
    roll' = tau_a (roll_cmd - roll);  pitch' = tau_a (pitch_cmd - pitch);  yaw' = yaw_rate;
    gimbal angles integrate their rates.
    """
    yaw = x[YAW]
    accel_fwd = GRAVITY_M_S2 * ca.tan(x[PITCH])
    accel_left = -GRAVITY_M_S2 * ca.tan(x[ROLL])
    cos_yaw, sin_yaw = ca.cos(yaw), ca.sin(yaw)
    ax = cos_yaw * accel_fwd - sin_yaw * accel_left - params.drag_per_s * x[VX]
    ay = sin_yaw * accel_fwd + cos_yaw * accel_left - params.drag_per_s * x[VY]
    tau = params.attitude_rate_per_s
    return ca.vertcat(
        x[VX],
        x[VY],
        u[U_VZ],
        ax,
        ay,
        tau * (u[U_ROLL] - x[ROLL]),
        tau * (u[U_PITCH] - x[PITCH]),
        u[U_YAW_RATE],
        u[U_GIMBAL_PITCH_RATE],
        u[U_GIMBAL_YAW_RATE],
    )


@dual
def discrete_step(
    x: ca.SX, u: ca.SX, dt: ca.SX, params: QuadrotorParams = DEFAULT_PARAMS
) -> ca.SX:
    """One explicit RK4 step of `dynamics` over dt seconds, input held constant."""
    k1 = dynamics(x, u, params)
    k2 = dynamics(x + dt / 2 * k1, u, params)
    k3 = dynamics(x + dt / 2 * k2, u, params)
    k4 = dynamics(x + dt * k3, u, params)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def hover_state(position: np.ndarray, yaw: float = 0.0, gimbal_pitch: float = 0.0) -> np.ndarray:
    """A level, motionless state (10,) at a world position (3,) with the given yaw."""
    x = np.zeros(STATE_DIM)
    x[PX:PZ + 1] = position
    x[YAW] = yaw
    x[GIMBAL_PITCH] = gimbal_pitch
    return x
