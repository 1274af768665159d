"""Firmware-like inner loop of one drone: piloting command -> rotor thrusts -> body wrench.

What a Parrot autopilot does with a piloting command, run at the physics rate:

- roll / pitch: a first-order reference model ``ref' = tau_a (cmd - ref)`` (tau_a =
  `QuadrotorParams.attitude_rate_per_s`) tracked by a high-bandwidth PD on the Euler angles with
  the reference's rate and acceleration fed forward; torques from the inertia, so the closed
  loop follows the reference closely and the whole behaves like docs/math.md's first-order lag;
- yaw: a rate loop on the Euler yaw rate;
- vertical: a velocity loop on world vz whose collective thrust is divided by
  cos(roll) cos(pitch) so tilting does not lose altitude;
- an X mixer to four rotor thrusts, yaw with the lowest priority (its differential thrust is
  cut to what fits after collective, roll and pitch, so hard yaw-rate commands never cost
  altitude or attitude), each thrust saturated to [0, max_thrust_to_weight m g / 4] and
  lagged first-order with `rotor_time_constant_s`; the wrench applied to the body comes from
  the lagged thrusts.

Frames: world ENU, body FLU; Euler angles are PyBullet's (roll about x, then pitch about y,
then yaw about z, R = Rz(yaw) Ry(pitch) Rx(roll)), which match model.py's signs: positive pitch
about body +y (left) puts the nose down, positive roll about body +x puts the right side down.
The loop is written once over CasADi symbols and compiled into one `casadi.Function` for all M
drones of a World; `InnerLoops.advance` evaluates it through CasADi's buffer API on
preallocated arrays (a couple of microseconds per physics step for the whole team, against about
13 per drone for the same arithmetic in Python floats).
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from cinema_env.model import GRAVITY_M_S2, QuadrotorParams
from cinema_env.symbolic import native

ATTITUDE_NATURAL_FREQUENCY_RAD_S = 25.0
"""Bandwidth of the attitude PD (rad/s): five times tau_a, below the rotor lag's 1/0.03 s."""
ATTITUDE_DAMPING = 0.9
"""Damping ratio of the attitude PD."""
YAW_RATE_GAIN_PER_S = 15.0
"""Yaw-rate loop: desired yaw acceleration per rad/s of rate error (1/s)."""
VERTICAL_SPEED_GAIN_PER_S = 5.0
"""Vertical-speed loop: desired vertical acceleration per m/s of speed error (1/s)."""
MIN_TILT_COMPENSATION = 0.5
"""Floor on cos(roll) cos(pitch) in the collective's tilt compensation."""

MEASUREMENT_SIZE = 10
"""Per drone: PyBullet quaternion (x, y, z, w) world_from_body, world linear velocity (m/s),
world angular velocity (rad/s), as `getBasePositionAndOrientation` / `getBaseVelocity` give
them."""
COMMAND_SIZE = 4
"""Per drone: vz (m/s, world up), roll (rad), pitch (rad), yaw rate (rad/s)."""
LOOP_STATE_SIZE = 6
"""Per drone: roll and pitch reference (rad), lagged thrusts of rotors FL, FR, RR, RL (N)."""
WRENCH_SIZE = 6
"""Per drone: force (N) and torque (N m) on the centre of mass, world ENU."""


def _drone_step(
    params: QuadrotorParams, dt_s: float, measurement: ca.SX, command: ca.SX, state: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """One physics step of one drone's loop: (wrench (6,), next loop state (6,))."""
    ixx, iyy, izz = params.inertia_kg_m2
    d = params.arm_length_m / math.sqrt(2.0)
    c = params.yaw_torque_per_thrust_m
    wn = ATTITUDE_NATURAL_FREQUENCY_RAD_S
    kp = wn * wn
    kd = 2.0 * ATTITUDE_DAMPING * wn
    tau_a = params.attitude_rate_per_s
    # Reference-rate coefficient: kd ref' plus the feed-forward -tau_a ref'.
    k_ref_rate = (kd - tau_a) * tau_a
    g_roll = ixx / (4.0 * d)  # rotor thrust per rad/s^2 of roll acceleration
    g_pitch = iyy / (4.0 * d)
    g_yaw = izz / (4.0 * c)
    quarter_mass = params.mass_kg / 4.0
    f_max = params.max_thrust_to_weight * params.mass_kg * GRAVITY_M_S2 / 4.0
    alpha = 1.0 - math.exp(-dt_s / params.rotor_time_constant_s)
    drag = params.mass_kg * params.drag_per_s
    decay = math.exp(-tau_a * dt_s)

    qx, qy, qz, qw = (measurement[i] for i in range(4))
    # Rotation matrix world_from_body.
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx_, wy_, wz_ = qw * qx, qw * qy, qw * qz
    r00 = 1.0 - 2.0 * (yy + zz)
    r01 = 2.0 * (xy - wz_)
    r02 = 2.0 * (xz + wy_)
    r10 = 2.0 * (xy + wz_)
    r11 = 1.0 - 2.0 * (xx + zz)
    r12 = 2.0 * (yz - wx_)
    r20 = 2.0 * (xz - wy_)
    r21 = 2.0 * (yz + wx_)
    r22 = 1.0 - 2.0 * (xx + yy)
    cos_pitch = ca.sqrt(r21 * r21 + r22 * r22)
    roll = ca.atan2(r21, r22)
    pitch = ca.atan2(-r20, cos_pitch)
    sin_roll = r21 / cos_pitch
    cos_roll = r22 / cos_pitch
    # Body rates (p, q, r) = R^T omega_world, then Euler rates.
    vx, vy, vz = measurement[4], measurement[5], measurement[6]
    wx, wy, wz = measurement[7], measurement[8], measurement[9]
    p = r00 * wx + r10 * wy + r20 * wz
    q = r01 * wx + r11 * wy + r21 * wz
    r = r02 * wx + r12 * wy + r22 * wz
    s = q * sin_roll + r * cos_roll
    roll_rate = p - s * r20 / cos_pitch
    pitch_rate = q * cos_roll - r * sin_roll
    yaw_rate = s / cos_pitch

    # Reference model (exact discretisation of ref' = tau_a (cmd - ref)), PD + feed-forward.
    cmd_vz, cmd_roll, cmd_pitch, cmd_yaw_rate = (command[i] for i in range(4))
    ref_roll = cmd_roll + (state[0] - cmd_roll) * decay
    roll_acc = k_ref_rate * (cmd_roll - ref_roll) + kp * (ref_roll - roll) - kd * roll_rate
    ref_pitch = cmd_pitch + (state[1] - cmd_pitch) * decay
    pitch_acc = k_ref_rate * (cmd_pitch - ref_pitch) + kp * (ref_pitch - pitch) - kd * pitch_rate
    yaw_acc = YAW_RATE_GAIN_PER_S * (cmd_yaw_rate - yaw_rate)
    # Body angular acceleration W(roll, pitch) (Euler accelerations), as rotor thrusts.
    ax = g_roll * (roll_acc + r20 * yaw_acc)
    ay = g_pitch * (cos_roll * pitch_acc + sin_roll * cos_pitch * yaw_acc)
    az = g_yaw * (cos_roll * cos_pitch * yaw_acc - sin_roll * pitch_acc)

    # Collective from the vertical-speed loop, compensated for tilt.
    tilt = ca.fmax(r22, MIN_TILT_COMPENSATION)
    quarter = quarter_mass * (GRAVITY_M_S2 + VERTICAL_SPEED_GAIN_PER_S * (cmd_vz - vz)) / tilt

    # X mixer: rotors FL (+d,+d, spin +), FR (+d,-d, -), RR (-d,-d, +), RL (-d,+d, -).
    # Yaw has the lowest priority (as in PX4's and Parrot's mixers): its differential thrust
    # is cut to what fits in [0, f_max] on every rotor after collective, roll and pitch.
    b0, b1, b2, b3 = quarter + ax - ay, quarter - ax - ay, quarter - ax + ay, quarter + ax + ay
    yaw_max = ca.fmin(ca.fmin(f_max - b0, f_max - b2), ca.fmin(b1, b3))
    yaw_min = ca.fmax(ca.fmax(-b0, -b2), ca.fmax(b1 - f_max, b3 - f_max))
    az = ca.fmax(ca.fmin(az, ca.fmax(yaw_max, 0.0)), ca.fmin(yaw_min, 0.0))
    # Saturation, then the first-order rotor lag.
    demands = (b0 + az, b1 - az, b2 + az, b3 - az)
    f0, f1, f2, f3 = (
        state[2 + i] + alpha * (ca.fmin(ca.fmax(f, 0.0), f_max) - state[2 + i])
        for i, f in enumerate(demands)
    )

    # Wrench of the lagged rotor thrusts, rotated to the world; drag is horizontal, world.
    total = f0 + f1 + f2 + f3
    bx = d * (f0 - f1 - f2 + f3)
    by = d * (f2 + f3 - f0 - f1)
    bz = c * (f0 - f1 + f2 - f3)
    wrench = ca.vertcat(
        total * r02 - drag * vx,
        total * r12 - drag * vy,
        total * r22,
        r00 * bx + r01 * by + r02 * bz,
        r10 * bx + r11 * by + r12 * bz,
        r20 * bx + r21 * by + r22 * bz,
    )
    return wrench, ca.vertcat(ref_roll, ref_pitch, f0, f1, f2, f3)


@functools.lru_cache(maxsize=32)
def _team_function(params: QuadrotorParams, dt_s: float, n_drones: int) -> ca.Function:
    """`team_loop_function` as `native` machine code."""
    return native(team_loop_function(params, dt_s, n_drones))


@functools.lru_cache(maxsize=32)
def team_loop_function(params: QuadrotorParams, dt_s: float, n_drones: int) -> ca.Function:
    """The loops of `n_drones` drones as one SX Function (measurements, commands, states) ->
    (wrenches, next states), every argument flat with the drones one after another."""
    measurements = ca.SX.sym("measurements", MEASUREMENT_SIZE * n_drones)
    commands = ca.SX.sym("commands", COMMAND_SIZE * n_drones)
    states = ca.SX.sym("states", LOOP_STATE_SIZE * n_drones)
    wrenches, next_states = [], []
    for j in range(n_drones):
        wrench, next_state = _drone_step(
            params, dt_s,
            measurements[MEASUREMENT_SIZE * j : MEASUREMENT_SIZE * (j + 1)],
            commands[COMMAND_SIZE * j : COMMAND_SIZE * (j + 1)],
            states[LOOP_STATE_SIZE * j : LOOP_STATE_SIZE * (j + 1)],
        )
        wrenches.append(wrench)
        next_states.append(next_state)
    return ca.Function(
        f"inner_loops_{n_drones}", [measurements, commands, states],
        [ca.vertcat(*wrenches), ca.vertcat(*next_states)],
    )


class InnerLoops:
    """Attitude / yaw-rate / vertical-speed controllers, mixers and rotor lags of M drones.

    The World writes each drone's PyBullet read-out into `measurements` (M * MEASUREMENT_SIZE)
    and its latched physical command into `commands` (M * COMMAND_SIZE); `advance` runs one
    physics step of every loop and leaves the force (N) and torque (N m) to apply to each
    body's centre of mass, world ENU, in `wrenches` (M * WRENCH_SIZE). Gyroscopic coupling
    (omega x I omega, below 1e-4 N m at the model's rates) is left to the PD to reject.
    """

    __slots__ = ("measurements", "commands", "wrenches", "_states", "current_state", "_buffers",
                 "_triggers", "_hover_weight")

    def __init__(self, params: QuadrotorParams, dt_s: float, n_drones: int) -> None:
        """`dt_s` is the physics step (s)."""
        self.measurements = np.zeros(MEASUREMENT_SIZE * n_drones)
        self.commands = np.zeros(COMMAND_SIZE * n_drones)
        self.wrenches = np.zeros(WRENCH_SIZE * n_drones)
        self._hover_weight = params.mass_kg * GRAVITY_M_S2 / 4.0
        # Two loop-state arrays and two bound evaluations, one reading each and writing the
        # other, so that no state is copied.
        self._states = (np.zeros(LOOP_STATE_SIZE * n_drones), np.zeros(LOOP_STATE_SIZE * n_drones))
        self.current_state = 0
        """Which of `state_buffers` holds the loop state (the tick plugin's steps set it)."""
        function = _team_function(params, dt_s, n_drones)
        buffers, triggers = [], []
        for source, target in ((0, 1), (1, 0)):
            buffer, trigger = function.buffer()
            arguments = (self.measurements, self.commands, self._states[source])
            # (casadi's stub lists set_arg's and set_res's C++ size argument, which SWIG takes
            # from the memoryview itself.)
            for k, array in enumerate(arguments):
                buffer.set_arg(k, array.data)  # type: ignore[call-arg]
            for k, array in enumerate((self.wrenches, self._states[target])):
                buffer.set_res(k, array.data)  # type: ignore[call-arg]
            buffers.append(buffer)
            triggers.append(trigger)
        self._buffers = tuple(buffers)
        """Kept alive: the triggers evaluate into them."""
        self._triggers = tuple(triggers)

    def reset(self, drone: int, roll: float, pitch: float) -> None:
        """Start drone `drone` from the given attitude (rad): reference there, zero command,
        rotors at the thrust that holds the weight."""
        tilt = max(math.cos(roll) * math.cos(pitch), MIN_TILT_COMPENSATION)
        hover = self._hover_weight / tilt
        self.commands[COMMAND_SIZE * drone : COMMAND_SIZE * (drone + 1)] = 0.0
        rows = slice(LOOP_STATE_SIZE * drone, LOOP_STATE_SIZE * (drone + 1))
        self._states[self.current_state][rows] = (roll, pitch, hover, hover, hover, hover)

    @property
    def state_buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """The two loop-state arrays (M * LOOP_STATE_SIZE): `advance` reads the one numbered
        `current_state` and writes the other (for `cinema_env.sim.tick_plugin`)."""
        return self._states

    def advance(self) -> None:
        """One physics step of every loop from the current `measurements` and `commands`."""
        current = self.current_state
        self._triggers[current]()
        self.current_state = 1 - current

    @property
    def rotor_thrusts_n(self) -> np.ndarray:
        """(M, 4) current (lagged) thrusts of rotors FL, FR, RR, RL (N)."""
        return self._states[self.current_state].reshape(-1, LOOP_STATE_SIZE)[:, 2:].copy()
