"""A MAVLink vehicle simulator: the project's quadrotor model behind a PX4- or ArduPilot-like
MAVLink interface on UDP, run as its own process (the protocol peer of the hardware tests).

    python -m cinema_env.hardware.vehicle_sim --link-port 14540 --start 0 0 2 0 0

It sends to the link at 127.0.0.1:``--link-port`` from a free port of its own, prints
``PORT <n>`` on its first stdout line and, when it ends (SIGTERM, SIGINT or
``--max-duration-s``), one JSON line summarising what it received and did.

Vehicle behaviour (wall-clock time, `--rate-hz` ticks, each integrated in steps of at most
20 ms with `cinema_env.model.discrete_step`):

- Disarmed: frozen at its pose (on a stand), reported on the ground.
- Armed, control mode (PX4 OFFBOARD / ArduPilot GUIDED_NOGPS): roll and pitch commands from the
  SET_ATTITUDE_TARGET quaternion; yaw rate = ``body_yaw_rate`` + `YAW_GAIN_PER_S` times the
  error to the quaternion's yaw; climb rate from thrust, the inverse of the link's map
  (PX4: vertical acceleration g (thrust cos roll cos pitch / hover - 1); ArduPilot: the
  climb-rate encoding); gimbal rates from GIMBAL_MANAGER_SET_PITCHYAW, clamped to the range.
  No setpoint for `SETPOINT_LOSS_S`, or no link heartbeat for `HEARTBEAT_LOSS_S`: it lands.
- Land mode (MAV_CMD_NAV_LAND or a failsafe): holds the x-y where landing began, descends at
  ``--land-speed``, disarms `AUTO_DISARM_S` after touchdown.
- Any other armed mode: holds position.

Telemetry at the tick rate: LOCAL_POSITION_NED, ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS (from
the gimbal component); EXTENDED_SYS_STATE at 10 Hz; HEARTBEAT at 1 Hz. Commands get
COMMAND_ACK. ``--misbehave`` adds, every tenth tick, garbage bytes, a position with a broken
CRC, one with an old timestamp and one with an old sequence number (each 100 m off).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import socket
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from cinema_env.hardware import frames
from cinema_env.hardware.mavlink import FLAVORS, AutopilotFlavor, FlightMode, ThrustMap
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
    hover_state,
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
GIMBAL_COMPONENT = mavlink.MAV_COMP_ID_GIMBAL


@dataclass
class _Setpoint:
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
    setpoint: _Setpoint = field(default_factory=_Setpoint)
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
        control, land = self.flavor.control_mode.custom_mode, self.flavor.land_mode.custom_mode
        if self.mode == control and (
            now - self.setpoint.received_s > SETPOINT_LOSS_S
            or now - self.link_heartbeat_s > HEARTBEAT_LOSS_S
        ):
            self.set_mode(land, now, "link or setpoint loss failsafe")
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


class VehicleServer:
    """The vehicle's MAVLink side: one UDP socket, receive, act, send telemetry."""

    def __init__(self, vehicle: Vehicle, link_port: int, system_id: int, misbehave: bool):
        self.vehicle = vehicle
        self.link = ("127.0.0.1", link_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, system_id, mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.mav.robust_parsing = True
        self.gimbal_mav = mavlink.MAVLink(None, system_id, GIMBAL_COMPONENT)
        self.system_id = system_id
        self.misbehave = misbehave
        self.rng = np.random.default_rng(0)
        self.received: Counter[str] = Counter()
        self.bad_packets = 0
        self.commands: list[tuple[int, int]] = []
        self.start_s = vehicle.origin_s = time.monotonic()

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def time_boot_ms(self, now: float) -> int:
        return int((now - self.start_s) * 1000)

    def send(self, message: mavlink.MAVLink_message, mav: mavlink.MAVLink | None = None) -> None:
        mav = self.mav if mav is None else mav
        data = bytes(message.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        self._sendto(data)

    def _sendto(self, data: bytes) -> None:
        with contextlib.suppress(OSError):  # the link is not listening (yet, or any more)
            self.sock.sendto(data, self.link)

    def receive(self, now: float) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            try:
                messages = self.mav.parse_buffer(data) or []
            except mavlink.MAVError:
                self.bad_packets += 1
                continue
            for message in messages:
                if isinstance(message, mavlink.MAVLink_bad_data):
                    self.bad_packets += 1
                    continue
                target = getattr(message, "target_system", self.system_id)
                if target not in (0, self.system_id):
                    continue
                self.received[message.get_type()] += 1
                self.handle(message, now)

    def handle(self, message: mavlink.MAVLink_message, now: float) -> None:
        vehicle, kind = self.vehicle, message.get_type()
        if kind == "HEARTBEAT":
            vehicle.link_heartbeat_s = now
        elif kind == "SET_ATTITUDE_TARGET":
            roll, pitch, yaw = frames.attitude_from_quaternion_ned(message.q)
            yaw_rate = 0.0
            if not message.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE:
                yaw_rate = float(frames.flu_frd([0.0, 0.0, message.body_yaw_rate])[2])
            vehicle.setpoint = _Setpoint(roll, pitch, yaw, yaw_rate, message.thrust, now)
        elif kind == "GIMBAL_MANAGER_SET_PITCHYAW":
            vehicle.gimbal_rates = np.array(
                frames.gimbal_mavlink(message.pitch_rate, message.yaw_rate)
            )
        elif kind == "COMMAND_LONG":
            result = self.command(message, now)
            self.commands.append((message.command, result))
            self.send(self.mav.command_ack_encode(message.command, result))

    def command(self, message: mavlink.MAVLink_message, now: float) -> int:
        vehicle, flavor = self.vehicle, self.vehicle.flavor
        accepted, denied = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED
        if message.command == mavlink.MAV_CMD_DO_SET_MODE:
            wanted = _mode_of(flavor, (message.param2, message.param3))
            if wanted is None:
                return denied
            streaming = now - vehicle.setpoint.received_s <= SETPOINT_LOSS_S
            if wanted == flavor.control_mode and not streaming:
                return denied  # PX4: OFFBOARD needs a setpoint stream first
            vehicle.set_mode(wanted.custom_mode, now, "DO_SET_MODE")
            return accepted
        if message.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if message.param1 == 1:
                vehicle.armed, vehicle.touchdown_s = True, None
                vehicle.set_mode(vehicle.mode, now, "armed")
                return accepted
            if vehicle.on_ground or message.param2 == 21196:
                vehicle.armed = False
                return accepted
            return denied
        if message.command == mavlink.MAV_CMD_NAV_LAND:
            if not vehicle.armed:
                return denied
            vehicle.set_mode(flavor.land_mode.custom_mode, now, "NAV_LAND")
            return accepted
        if message.command == mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE:
            return accepted
        return mavlink.MAV_RESULT_UNSUPPORTED

    def telemetry(self, now: float, tick: int) -> None:
        vehicle, x = self.vehicle, self.vehicle.x
        stamp = self.time_boot_ms(now)
        position = frames.enu_ned(x[:3])
        velocity = frames.enu_ned([x[VX], x[VY], vehicle.vz])
        self.send(self.mav.local_position_ned_encode(stamp, *position, *velocity))
        roll, pitch, yaw = frames.euler_enu_ned(x[ROLL], x[PITCH], x[YAW])
        self.send(self.mav.attitude_encode(stamp, roll, pitch, yaw, 0.0, 0.0, 0.0))
        gimbal = frames.gimbal_mavlink(x[GIMBAL_PITCH], x[GIMBAL_YAW])
        q = frames.quaternion_from_euler(0.0, *gimbal)
        self.send(
            self.gimbal_mav.gimbal_device_attitude_status_encode(
                0, 0, stamp, mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, q.tolist(),
                math.nan, math.nan, math.nan, 0,
            ),
            self.gimbal_mav,
        )
        if tick % 5 == 0:
            landed = (
                mavlink.MAV_LANDED_STATE_ON_GROUND if vehicle.on_ground
                else mavlink.MAV_LANDED_STATE_IN_AIR
            )
            self.send(self.mav.extended_sys_state_encode(0, landed))
        if self.misbehave and tick % 10 == 5:
            self._misbehave(stamp, position, velocity)

    def heartbeat(self) -> None:
        vehicle = self.vehicle
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if vehicle.armed else 0
        )
        state = mavlink.MAV_STATE_ACTIVE if vehicle.armed else mavlink.MAV_STATE_STANDBY
        self.send(self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, vehicle.flavor.mav_autopilot, base, vehicle.mode, state
        ))

    def _misbehave(self, stamp: int, position: np.ndarray, velocity: np.ndarray) -> None:
        """Garbage, a broken CRC, an old timestamp and an old sequence number, 100 m off."""
        self._sendto(self.rng.integers(0, 256, size=40, dtype=np.uint8).tobytes())
        off = position + 100.0
        message = self.mav.local_position_ned_encode(stamp, *off, *velocity)
        corrupt = bytearray(message.pack(self.mav))
        corrupt[-1] ^= 0xFF
        self.mav.seq = (self.mav.seq + 1) % 256
        self._sendto(bytes(corrupt))
        self.send(self.mav.local_position_ned_encode(max(stamp - 500, 0), *off, *velocity))
        current = self.mav.seq
        self.mav.seq = (current - 10) % 256
        self._sendto(bytes(message.pack(self.mav)))
        self.mav.seq = current

    def summary(self) -> dict[str, object]:
        vehicle = self.vehicle
        return {
            "received": dict(self.received),
            "bad_packets": self.bad_packets,
            "commands": self.commands,
            "events": vehicle.events,
            "armed": vehicle.armed,
            "mode": vehicle.mode,
            "state": vehicle.x.tolist(),
        }


def _mode_of(flavor: AutopilotFlavor, params: tuple[float, float]) -> FlightMode | None:
    for mode in (flavor.control_mode, flavor.land_mode):
        if mode.set_mode_params == (float(params[0]), float(params[1])):
            return mode
    return None


def serve(server: VehicleServer, rate_hz: float, max_duration_s: float) -> None:
    """Run ticks at `rate_hz` (wall clock) until SIGTERM/SIGINT or `max_duration_s`."""
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    period = 1.0 / rate_hz
    last = next_tick = time.monotonic()
    tick, next_heartbeat = 0, last
    while not stopping and last - server.start_s < max_duration_s:
        now = time.monotonic()
        server.receive(now)
        elapsed = now - last
        steps = max(1, math.ceil(elapsed / MAX_SUBSTEP_S))
        for _ in range(steps):
            server.vehicle.step(now, elapsed / steps)
        last = now
        server.telemetry(now, tick)
        if now >= next_heartbeat:
            server.heartbeat()
            next_heartbeat = now + 1.0
        tick += 1
        next_tick += period
        while (remaining := next_tick - time.monotonic()) > 0 and not stopping:
            time.sleep(min(remaining, 0.005))
            server.receive(time.monotonic())
        next_tick = max(next_tick, time.monotonic() - period)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--link-port", type=int, required=True)
    parser.add_argument(
        "--start", type=float, nargs=5, default=(0.0, 0.0, 2.0, 0.0, 0.0),
        metavar=("X", "Y", "Z", "YAW", "GIMBAL_PITCH"),
        help="start pose: world ENU position (m), yaw and gimbal pitch (rad, down positive)",
    )
    parser.add_argument("--flavor", choices=sorted(FLAVORS), default="px4")
    parser.add_argument("--system-id", type=int, default=1)
    parser.add_argument("--rate-hz", type=float, default=50.0)
    parser.add_argument("--land-speed", type=float, default=1.0, help="m/s")
    parser.add_argument("--hover-thrust", type=float, default=ThrustMap().hover_thrust)
    parser.add_argument("--max-duration-s", type=float, default=120.0)
    parser.add_argument("--misbehave", action="store_true")
    args = parser.parse_args(argv)
    x, y, z, yaw, gimbal_pitch = args.start
    flavor = FLAVORS[args.flavor]
    initial_mode = {"px4": 3 << 16, "ardupilot": 5}[flavor.name]  # POSCTL / LOITER
    vehicle = Vehicle(
        flavor, hover_state(np.array([x, y, z]), yaw, gimbal_pitch),
        ThrustMap(hover_thrust=args.hover_thrust), args.land_speed, mode=initial_mode,
    )
    server = VehicleServer(vehicle, args.link_port, args.system_id, args.misbehave)
    print(f"PORT {server.port}", flush=True)
    try:
        serve(server, args.rate_hz, args.max_duration_s)
    finally:
        print(json.dumps(server.summary()), flush=True)
        server.sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
