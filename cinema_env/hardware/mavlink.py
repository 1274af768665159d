"""MAVLink link (PX4 OFFBOARD / ArduPilot GUIDED_NOGPS) over UDP, with pymavlink's codec.

What goes out (MAVLink 2, from `MavlinkConfig.system_id` / ``component_id``):

- HEARTBEAT at 1 Hz (type ONBOARD_CONTROLLER).
- While this link is flying the drone, at `MavlinkConfig.setpoint_hz`:
  GIMBAL_MANAGER_SET_PITCHYAW with the gimbal rates (angles NaN, yaw in the vehicle frame),
  then SET_ATTITUDE_TARGET with the attitude quaternion, the yaw rate as ``body_yaw_rate``
  feed-forward (roll and pitch rates ignored) and a collective ``thrust``, all made from u as
  `cinema_env.hardware.mavlink_setpoint` says (the yaw setpoint kept within
  `yaw_lead_max_rad` of the measured yaw).
- COMMAND_LONG, each retried until its COMMAND_ACK: DO_SET_MODE, COMPONENT_ARM_DISARM,
  DO_GIMBAL_MANAGER_CONFIGURE, NAV_LAND; and (`send_zoom`, not waiting for an ack) a zooming
  drone's SET_CAMERA_ZOOM to the camera component (`cinema_env.hardware.camera_zoom`).

What comes in (from the vehicle the link locked on to, `mavlink_inbound.InboundFilter`):
HEARTBEAT (armed flag, custom mode), LOCAL_POSITION_NED, ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS,
EXTENDED_SYS_STATE, COMMAND_ACK. Undecodable bytes, bad CRCs, bad signatures, other senders,
repeated or older sequence numbers, non-finite or degenerate telemetry and telemetry with an
older ``time_boot_ms`` are dropped and counted by reason (`LinkStatus.dropped`), never stored.
With `MavlinkConfig.signing_key` every packet out is signed and every unsigned one refused
(`mavlink_signing`). Until the link has taken control it streams nothing but its heartbeat;
policy inputs are forwarded only while the vehicle reports armed and in the control mode (before
that, and after a pilot switches modes, the stream holds a level, zero-climb setpoint).
"""

from __future__ import annotations

import collections
import logging
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from cinema_env.hardware import frames
from cinema_env.hardware.autopilot import PX4, AutopilotFlavor, ThrustMap
from cinema_env.hardware.camera_zoom import ZOOM_PERCENT_QUANTUM, ZoomDeduplicator, zoom_percent
from cinema_env.hardware.link import DroneTelemetry, LinkError, LinkLostError, LinkStatus
from cinema_env.hardware.mavlink_inbound import InboundFilter
from cinema_env.hardware.mavlink_setpoint import next_yaw_setpoint, setpoint
from cinema_env.hardware.mavlink_signing import Codec, enable_signing
from cinema_env.model import (
    U_YAW_RATE,
)
from cinema_env.zoom import BEBOP2_ZOOM, ZoomLimits

_LOG = logging.getLogger(__name__)

TELEMETRY_KINDS = ("LOCAL_POSITION_NED", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS")
"""The messages `MavlinkLink.telemetry` is made of."""
_AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1
"""The component commands go to before the link has locked on to a vehicle."""


@dataclass(frozen=True)
class MavlinkConfig:
    """Addresses, ids, rates and timeouts of a `MavlinkLink` (seconds, Hz)."""

    listen_host: str = "127.0.0.1"
    listen_port: int = 14540
    """UDP port the link listens on (PX4 SITL's offboard port); 0 picks a free one. The link
    replies to the address the vehicle's packets come from."""
    flavor: AutopilotFlavor = PX4
    thrust: ThrustMap = field(default_factory=ThrustMap)
    system_id: int = 245
    component_id: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int | None = None
    """The vehicle's system id; None: the first autopilot heartbeat's."""
    signing_key: bytes | None = field(default=None, repr=False)
    """32-byte MAVLink 2 signing key (`mavlink_signing.parse_signing_key`); None: unsigned."""
    signing_link_id: int = 0
    """The link id in this link's signatures (0..255)."""
    setpoint_hz: float = 50.0
    heartbeat_period_s: float = 1.0
    heartbeat_timeout_s: float = 3.0
    """No vehicle heartbeat for this long: the link is lost."""
    yaw_lead_max_rad: float = 0.5
    command_timeout_s: float = 1.0
    command_retries: int = 3
    prestream_s: float = 0.5
    """Setpoints streamed before asking for the control mode (PX4 refuses OFFBOARD without)."""
    control_timeout_s: float = 5.0
    """How long `take_control` waits for the heartbeat to show armed and in control."""
    land_wait_s: float = 20.0
    """How long `stop` waits for touchdown (and the autopilot's own disarm) after landing."""
    gimbal_device_id: int = 0
    """GIMBAL_MANAGER_SET_PITCHYAW.gimbal_device_id (0: all gimbals)."""
    camera_component_id: int = mavlink.MAV_COMP_ID_CAMERA
    camera_zoom: ZoomLimits = BEBOP2_ZOOM
    """The camera's (component's) zoom range: 100 % of ZOOM_TYPE_RANGE is its largest factor."""
    setpoint_clock: Callable[[], float] = time.monotonic
    """Time base (s) of SET_ATTITUDE_TARGET.time_boot_ms and of the yaw-setpoint integration.
    A `lockstep.LockstepClock` makes a vehicle_sim started with --lockstep advance exactly to
    each stamp."""


def _encode(mav: mavlink.MAVLink, message: mavlink.MAVLink_message) -> bytes:
    """Pack one message with the encoder's sequence number, then advance it (as MAVLink.send)."""
    data = message.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return bytes(data)


class MavlinkLink:
    """One vehicle over MAVLink/UDP; a background thread receives, heartbeats and streams.

    Call `open` (wait for the vehicle's heartbeat), then `take_control`, `send_input` each
    control step, and `stop` at the end. `telemetry` is the latest state converted to world
    ENU / body FLU with `cinema_env.hardware.frames`.
    """

    def __init__(self, config: MavlinkConfig = MavlinkConfig(), dry_run: bool = False) -> None:
        self.config = config
        self.dry_run = dry_run
        self.would_send: collections.Counter[str] = collections.Counter()
        """Dry run: how many messages of each type the link would have sent."""
        self._mav = Codec(None, config.system_id, config.component_id)
        self._mav.robust_parsing = True
        if config.signing_key is not None:
            enable_signing(self._mav, config.signing_key, config.signing_link_id)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((config.listen_host, config.listen_port))
        self._sock.setblocking(False)
        self._lock = threading.Lock()
        self._acks = threading.Condition(self._lock)
        self._ack_results: dict[int, int] = {}
        self._inbound = InboundFilter(config.target_system)
        self._peer: tuple[str, int] | None = None
        self._target: tuple[int, int] = (0, _AUTOPILOT_COMPONENT)
        """(system, component) that commands and setpoints address (locked on the vehicle)."""
        self._heartbeat_s = -math.inf
        self._armed = False
        self._custom_mode = -1
        self._landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self._local: tuple[np.ndarray, np.ndarray, float] | None = None
        self._attitude: tuple[np.ndarray, float] | None = None
        self._gimbal: tuple[np.ndarray, float] | None = None
        self._streaming = False
        self._input: np.ndarray | None = None
        self._yaw_setpoint = 0.0
        self._last_setpoint_s: float | None = None
        self._zoom_sent = ZoomDeduplicator(ZOOM_PERCENT_QUANTUM)
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mavlink-link", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        """The UDP port this link listens on."""
        return int(self._sock.getsockname()[1])

    # -- Link protocol -------------------------------------------------------------------------

    def open(self, timeout_s: float = 10.0) -> None:
        """Wait for the vehicle's first heartbeat; raise `LinkLostError` after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        while not self.status().connected:
            if time.monotonic() > deadline:
                raise LinkLostError(
                    f"no heartbeat on udp {self.config.listen_host}:{self.port} in {timeout_s} s"
                )
            time.sleep(0.01)

    def take_control(self) -> None:
        """Stream a level hold setpoint, switch to the control mode, take the gimbal, arm;
        return once the heartbeat shows armed and in control (`LinkError` otherwise)."""
        config = self.config
        telemetry = self.telemetry()
        if telemetry is None:
            raise LinkError("take_control needs telemetry (LOCAL_POSITION_NED, ATTITUDE, gimbal)")
        with self._lock:
            self._yaw_setpoint = float(telemetry.attitude[2])
            self._streaming = True
        if self.dry_run:
            _LOG.info(
                "dry run: would set %s, configure the gimbal and arm",
                config.flavor.control_mode.name,
            )
            return
        time.sleep(config.prestream_s)
        self._command(
            mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            *config.flavor.control_mode.set_mode_params,
        )
        gimbal_result = self._command(
            mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, config.system_id, config.component_id,
            -1, -1, 0, 0, config.gimbal_device_id, required=False,
        )
        if gimbal_result != mavlink.MAV_RESULT_ACCEPTED:
            _LOG.warning("gimbal manager refused control (result %s): gimbal rates may be ignored",
                         gimbal_result)
        self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        deadline = time.monotonic() + config.control_timeout_s
        while not self.status().in_control:
            if time.monotonic() > deadline:
                raise LinkError(f"vehicle not armed in {config.flavor.control_mode.name}")
            time.sleep(0.01)

    def send_input(self, u: np.ndarray) -> None:
        """Stream physical input u (6,) (model units) from now on; `ValueError` unless it is
        6 finite numbers."""
        value = np.array(u, dtype=float)
        if value.shape != (6,) or not np.all(np.isfinite(value)):
            raise ValueError(f"MavlinkLink input must be 6 finite numbers, got {value.tolist()}")
        with self._lock:
            self._input = value

    def send_zoom(self, zoom: float) -> None:
        """SET_CAMERA_ZOOM to `zoom` (zoom factor, `cinema_env.zoom`) as a ZOOM_TYPE_RANGE
        percentage, to the camera component, when it differs from the last level sent."""
        percent = zoom_percent(float(zoom), self.config.camera_zoom)
        if self._zoom_sent.fresh(percent):
            self._write(self._mav.command_long_encode(
                self._target[0], self.config.camera_component_id,
                mavlink.MAV_CMD_SET_CAMERA_ZOOM, 0, mavlink.ZOOM_TYPE_RANGE, percent, 0, 0, 0, 0, 0,
            ))

    def telemetry(self) -> DroneTelemetry | None:
        """Latest position, velocity, attitude and gimbal (ENU/FLU), or None before all arrived."""
        with self._lock:
            if self._local is None or self._attitude is None or self._gimbal is None:
                return None
            position, velocity, t_local = self._local
            attitude, t_att = self._attitude
            gimbal, t_gimbal = self._gimbal
        return DroneTelemetry(
            position.copy(), velocity.copy(), attitude.copy(), gimbal.copy(),
            min(t_local, t_att, t_gimbal),
        )

    def vehicle_time_ms(self) -> int | None:
        """The vehicle's clock (time_boot_ms) of the oldest of the latest LOCAL_POSITION_NED,
        ATTITUDE and GIMBAL_DEVICE_ATTITUDE_STATUS; None before all three arrived."""
        with self._lock:
            return self._inbound.telemetry_stamp_ms(TELEMETRY_KINDS)

    def status(self) -> LinkStatus:
        """Health and flight state from the latest heartbeat and EXTENDED_SYS_STATE."""
        flavor = self.config.flavor
        with self._lock:
            connected = time.monotonic() - self._heartbeat_s < self.config.heartbeat_timeout_s
            return LinkStatus(
                connected=connected,
                armed=self._armed,
                in_control=connected and self._armed
                and self._custom_mode == flavor.control_mode.custom_mode,
                landing=self._custom_mode == flavor.land_mode.custom_mode,
                on_ground=self._landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
                dropped=dict(self._inbound.dropped),
            )

    def land(self) -> None:
        """MAV_CMD_NAV_LAND (the autopilot holds x-y and descends); stop streaming setpoints."""
        with self._lock:
            self._streaming = False
        self._command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    def disarm(self) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(0): stop the motors (the autopilot refuses in the air)."""
        self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    def stop(self) -> None:
        """Land if flying it, wait for touchdown, disarm if still armed on the ground, close."""
        if self._closed:
            return
        try:
            status = self.status()
            if status.connected and not self.dry_run:
                if status.in_control:
                    self.land()
                deadline = time.monotonic() + self.config.land_wait_s
                while self.status().armed and not self.status().on_ground:
                    if time.monotonic() > deadline or not self.status().connected:
                        break
                    time.sleep(0.02)
                if self.status().armed and self.status().on_ground:
                    self.disarm()
        finally:
            self.close()

    def close(self) -> None:
        """Stop the thread and close the socket (no land or disarm: see `stop`)."""
        self._closed = True
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()

    # -- commands ------------------------------------------------------------------------------

    def _command(self, command: int, *params: float, required: bool = True) -> int:
        """Send COMMAND_LONG until its COMMAND_ACK; the MAV_RESULT. `LinkError` when `required`
        and not accepted (or never acknowledged)."""
        values = list(params) + [0.0] * (7 - len(params))
        if self.dry_run:
            self.would_send["COMMAND_LONG"] += 1
            _LOG.info("dry run: would send COMMAND_LONG %d %s", command, values)
            return mavlink.MAV_RESULT_ACCEPTED
        result: int | None = None
        for attempt in range(self.config.command_retries):
            with self._lock:
                self._ack_results.pop(command, None)
            with self._lock:
                system, component = self._target
            message = self._mav.command_long_encode(
                system, component, command, attempt, *values
            )
            self._write(message)
            with self._acks:
                self._acks.wait_for(
                    lambda: command in self._ack_results, timeout=self.config.command_timeout_s
                )
                result = self._ack_results.pop(command, None)
            if result is not None:
                break
        if required and result != mavlink.MAV_RESULT_ACCEPTED:
            raise LinkError(f"command {command} not accepted (result {result})")
        return mavlink.MAV_RESULT_FAILED if result is None else result

    # -- background thread ---------------------------------------------------------------------

    def _write(self, message: mavlink.MAVLink_message) -> None:
        """The one place bytes leave the link (nothing in dry run)."""
        if self.dry_run:
            self.would_send[message.get_type()] += 1
            _LOG.debug("dry run: would send %s", message)
            return
        with self._lock:
            data = _encode(self._mav, message)
            peer = self._peer
        if peer is not None:
            self._sock.sendto(data, peer)

    def _run(self) -> None:
        config = self.config
        next_heartbeat = next_setpoint = time.monotonic()
        announced = False
        setpoint_period = 1.0 / config.setpoint_hz
        while not self._stop.is_set():
            now = time.monotonic()
            wait = max(0.0, min(next_heartbeat, next_setpoint) - now)
            readable, _, _ = select.select([self._sock], [], [], min(wait, 0.01))
            if readable:
                self._receive()
            now = time.monotonic()
            if not announced and self._peer is not None:  # greet a vehicle as soon as it appears
                announced, next_heartbeat = True, now
            if now >= next_heartbeat:
                next_heartbeat = now + config.heartbeat_period_s
                self._write(self._mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink.MAV_STATE_ACTIVE,
                ))
            if now >= next_setpoint:
                next_setpoint = max(next_setpoint + setpoint_period, now)
                self._stream_setpoint()

    def _receive(self) -> None:
        while True:
            try:
                data, address = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # closed under us, or an ICMP port-unreachable reported on read
                return
            try:
                messages = self._mav.parse_buffer(data) or []
            except mavlink.MAVError:
                messages = [mavlink.MAVLink_bad_data(bytearray(data), "undecodable")]
            for message in messages:
                with self._lock:
                    accepted = self._inbound.accept(message, address)
                    vehicle = self._inbound.vehicle
                    if vehicle is not None and self._peer is None:
                        self._peer = vehicle.address
                        self._target = (vehicle.system, vehicle.component)
                        _LOG.info("locked on to system %d component %d at %s:%d",
                                  vehicle.system, vehicle.component, *vehicle.address)
                if accepted:
                    self._handle(message)

    def _handle(self, message: mavlink.MAVLink_message) -> None:
        """Store an accepted message (the filter passed only the locked vehicle's)."""
        kind, now = message.get_type(), time.monotonic()
        with self._lock:
            if kind == "HEARTBEAT":
                self._heartbeat_s = now
                self._armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self._custom_mode = message.custom_mode
            elif kind == "LOCAL_POSITION_NED":
                position = frames.enu_ned([message.x, message.y, message.z])
                velocity = frames.enu_ned([message.vx, message.vy, message.vz])
                self._local = (position, velocity, now)
            elif kind == "ATTITUDE":
                attitude = frames.euler_enu_ned(message.roll, message.pitch, message.yaw)
                self._attitude = (np.array(attitude), now)
            elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
                _, pitch, yaw = frames.euler_from_quaternion(message.q)
                self._gimbal = (np.array(frames.gimbal_mavlink(pitch, yaw)), now)
            elif kind == "EXTENDED_SYS_STATE":
                self._landed_state = message.landed_state
            elif kind == "COMMAND_ACK":
                self._ack_results[message.command] = message.result
                self._acks.notify_all()

    def _stream_setpoint(self) -> None:
        """One GIMBAL_MANAGER_SET_PITCHYAW, then one SET_ATTITUDE_TARGET (its time_boot_ms is
        `MavlinkConfig.setpoint_clock`, read before the input: a setpoint stamped t carries an
        input sent before t), from the latest input."""
        stamp_s = self.config.setpoint_clock()
        telemetry = self.telemetry()
        status = self.status()
        with self._lock:
            if not self._streaming or telemetry is None:
                return
            u = self._input if (status.in_control and self._input is not None) else np.zeros(6)
            last, self._last_setpoint_s = self._last_setpoint_s, stamp_s
            dt = 1.0 / self.config.setpoint_hz if last is None else stamp_s - last
            self._yaw_setpoint = next_yaw_setpoint(
                self._yaw_setpoint, u[U_YAW_RATE], dt, float(telemetry.attitude[2]),
                self.config.yaw_lead_max_rad,
            )
            yaw_setpoint = self._yaw_setpoint
        target_setpoint = setpoint(u, telemetry, yaw_setpoint, self.config.flavor,
                                   self.config.thrust)
        with self._lock:
            target, component = self._target
        ignore = (
            mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
        )
        self._write(self._mav.gimbal_manager_set_pitchyaw_encode(
            target, component, mavlink.GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME,
            self.config.gimbal_device_id, math.nan, math.nan, target_setpoint.gimbal_pitch_rate,
            target_setpoint.gimbal_yaw_rate,
        ))
        self._write(self._mav.set_attitude_target_encode(
            round(stamp_s * 1000) & 0xFFFFFFFF, target, component, ignore,
            target_setpoint.quaternion.tolist(), 0.0, 0.0, target_setpoint.body_yaw_rate,
            target_setpoint.thrust,
        ))
