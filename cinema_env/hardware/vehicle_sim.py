"""A MAVLink vehicle simulator: the project's quadrotor model behind a PX4- or ArduPilot-like
MAVLink interface on UDP, run as its own process (the protocol peer of the hardware tests).

    python -m cinema_env.hardware.vehicle_sim --link-port 14540 --start 0 0 2 0 0

It sends to the link at 127.0.0.1:``--link-port`` from a free port of its own, prints
``PORT <n>`` on its first stdout line and, when it ends (SIGTERM, SIGINT or
``--max-duration-s``), one JSON line summarising what it received and did.

Vehicle behaviour (wall-clock time, `--rate-hz` ticks, each integrated in steps of at most
20 ms with `cinema_env.model.discrete_step`; with ``--lockstep``, while armed in the control
mode, the physics instead advances exactly to the ``time_boot_ms`` of each SET_ATTITUDE_TARGET
with that setpoint, and the telemetry is sent then, stamped with that time: see
`cinema_env.hardware.lockstep`; failsafes keep wall time):

- Disarmed: frozen at its pose (on a stand), reported on the ground.
- Armed: `cinema_env.hardware.vehicle_model.Vehicle` (control mode, land mode, position hold,
  failsafes).

Telemetry at the tick rate: LOCAL_POSITION_NED, ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS (from
the gimbal component); EXTENDED_SYS_STATE at 10 Hz; HEARTBEAT at 1 Hz. Commands get
COMMAND_ACK. ``--misbehave`` adds, every tenth tick, garbage bytes, a position with a broken
CRC, one with an old timestamp and one with an old sequence number (each 100 m off), and
poisoned telemetry with fresh sequence numbers and timestamps: a NaN position, an infinite
velocity, a NaN yaw, an all-zero and a non-unit gimbal quaternion. ``--signing-key`` signs
everything it sends and ignores unsigned or wrongly signed packets (MAVLink 2 signing).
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

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from cinema_env.hardware import frames
from cinema_env.hardware.autopilot import FLAVORS, AutopilotFlavor, FlightMode, ThrustMap
from cinema_env.hardware.mavlink_signing import Codec, enable_signing, parse_signing_key
from cinema_env.hardware.vehicle_model import (
    MAX_SUBSTEP_S,
    SETPOINT_LOSS_S,
    Setpoint,
    Vehicle,
)
from cinema_env.model import GIMBAL_PITCH, GIMBAL_YAW, PITCH, ROLL, VX, VY, YAW, hover_state

GIMBAL_COMPONENT = mavlink.MAV_COMP_ID_GIMBAL


class VehicleServer:
    """The vehicle's MAVLink side: one UDP socket, receive, act, send telemetry."""

    def __init__(self, vehicle: Vehicle, link_port: int, system_id: int, misbehave: bool,
                 signing_key: bytes | None = None, lockstep: bool = False):
        self.vehicle = vehicle
        self.link = ("127.0.0.1", link_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = Codec(None, system_id, mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.mav.robust_parsing = True
        self.gimbal_mav = Codec(None, system_id, GIMBAL_COMPONENT)
        if signing_key is not None:
            enable_signing(self.mav, signing_key)
            enable_signing(self.gimbal_mav, signing_key)
        self.system_id = system_id
        self.misbehave = misbehave
        self.rng = np.random.default_rng(0)
        self.received: Counter[str] = Counter()
        self.bad_packets = 0
        self.commands: list[tuple[int, int]] = []
        self.zoom_percent: list[float] = []
        """Every SET_CAMERA_ZOOM level accepted (ZOOM_TYPE_RANGE percent), in order."""
        self.start_s = vehicle.origin_s = time.monotonic()
        self.lockstep = lockstep
        self.clock_ms = 0.0
        """The vehicle's clock (time_boot_ms): wall time since start, except that lockstep
        moves it to each setpoint's stamp."""
        self.tick = 0
        self.synced = False
        """Lockstep: the clock has jumped to the first setpoint's stamp since control began."""

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def time_boot_ms(self) -> int:
        return int(round(self.clock_ms))

    @property
    def lockstepping(self) -> bool:
        """Lockstep is on and the vehicle flies the link's setpoints."""
        return self.lockstep and self.vehicle.in_control_mode

    def advance_to(self, stamp_ms: int, now: float) -> None:
        """Lockstep: integrate from the vehicle's clock to `stamp_ms` with the setpoint just
        received, then report telemetry at that time (nothing when the stamp is not ahead).
        The first setpoint after control begins only moves the clock forward to its stamp."""
        if not self.synced:
            self.synced = True
            self.clock_ms = max(self.clock_ms, float(stamp_ms))
            self.telemetry(self.tick)
            self.tick += 1
            return
        dt = (stamp_ms - self.clock_ms) / 1000
        if dt <= 0:
            return
        steps = max(1, math.ceil(dt / MAX_SUBSTEP_S - 1e-9))
        for _ in range(steps):
            self.vehicle.step(now, dt / steps)
        self.clock_ms = float(stamp_ms)
        self.telemetry(self.tick)
        self.tick += 1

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
            vehicle.setpoint = Setpoint(roll, pitch, yaw, yaw_rate, message.thrust, now)
            if self.lockstepping:
                self.advance_to(message.time_boot_ms, now)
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
        if message.command == mavlink.MAV_CMD_SET_CAMERA_ZOOM:
            if message.param1 != mavlink.ZOOM_TYPE_RANGE or not 0 <= message.param2 <= 100:
                return denied
            self.zoom_percent.append(float(message.param2))
            return accepted
        return mavlink.MAV_RESULT_UNSUPPORTED

    def telemetry(self, tick: int) -> None:
        vehicle, x = self.vehicle, self.vehicle.x
        stamp = self.time_boot_ms()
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
        """Garbage, a broken CRC, an old timestamp and an old sequence number, 100 m off; then
        poisoned values with a fresh sequence number and timestamp."""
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
        fresh = stamp + 1
        nan, inf = math.nan, math.inf
        self.send(self.mav.local_position_ned_encode(fresh, nan, *position[1:], *velocity))
        self.send(self.mav.local_position_ned_encode(fresh, *position, inf, *velocity[1:]))
        self.send(self.mav.attitude_encode(fresh, 0.0, 0.0, nan, 0.0, 0.0, 0.0))
        flags = mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
        for q in ([0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0]):
            self.send(self.gimbal_mav.gimbal_device_attitude_status_encode(
                0, 0, fresh, flags, q, nan, nan, nan, 0,
            ), self.gimbal_mav)

    def summary(self) -> dict[str, object]:
        vehicle = self.vehicle
        return {
            "received": dict(self.received),
            "bad_packets": self.bad_packets,
            "commands": self.commands,
            "zoom_percent": self.zoom_percent,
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
    """Run ticks at `rate_hz` (wall clock) until SIGTERM/SIGINT or `max_duration_s`; while
    lockstepping, the ticks only send heartbeats and check the failsafes."""
    stopping = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.append(True))
    period = 1.0 / rate_hz
    last = next_tick = time.monotonic()
    next_heartbeat = last
    while not stopping and last - server.start_s < max_duration_s:
        now = time.monotonic()
        server.receive(now)
        elapsed = now - last
        last = now
        if server.lockstepping:
            server.vehicle.failsafe(now)
        else:
            server.synced = False
            steps = max(1, math.ceil(elapsed / MAX_SUBSTEP_S))
            for _ in range(steps):
                server.vehicle.step(now, elapsed / steps)
            server.clock_ms += elapsed * 1000
            server.telemetry(server.tick)
            server.tick += 1
        if now >= next_heartbeat:
            server.heartbeat()
            next_heartbeat = now + 1.0
        next_tick += period
        while (remaining := next_tick - time.monotonic()) > 0 and not stopping:
            time.sleep(min(remaining, 0.005 if not server.lockstepping else 0.0005))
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
    parser.add_argument("--lockstep", action="store_true",
                        help="in the control mode, advance to each setpoint's time_boot_ms")
    parser.add_argument("--signing-key", default=None, metavar="HEX_OR_FILE",
                        help="MAVLink 2 signing key (64 hex digits or a file)")
    args = parser.parse_args(argv)
    x, y, z, yaw, gimbal_pitch = args.start
    flavor = FLAVORS[args.flavor]
    initial_mode = {"px4": 3 << 16, "ardupilot": 5}[flavor.name]  # POSCTL / LOITER
    vehicle = Vehicle(
        flavor, hover_state(np.array([x, y, z]), yaw, gimbal_pitch),
        ThrustMap(hover_thrust=args.hover_thrust), args.land_speed, mode=initial_mode,
    )
    key = None if args.signing_key is None else parse_signing_key(args.signing_key)
    server = VehicleServer(
        vehicle, args.link_port, args.system_id, args.misbehave, key, args.lockstep
    )
    print(f"PORT {server.port}", flush=True)
    try:
        serve(server, args.rate_hz, args.max_duration_s)
    finally:
        print(json.dumps(server.summary()), flush=True)
        server.sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
