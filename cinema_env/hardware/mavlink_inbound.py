"""Which received MAVLink messages a link believes: `InboundFilter`.

A link locks on to one vehicle: the first HEARTBEAT from an autopilot (of
`MavlinkConfig.target_system` when that is set) fixes the vehicle's system id, its autopilot
component id and the UDP source address. From then on only that address and system count; of
its components, the autopilot's messages are read, and GIMBAL_DEVICE_ATTITUDE_STATUS from the
first component that sends one. Everything else is dropped and counted by `Drop` reason:
undecodable bytes and bad checksums, bad or missing signatures (when signing is on), other
senders (including a second local sender spoofing the vehicle's system id: its source address
differs), other components, sequence numbers not ahead of the sender's last one, telemetry
with a non-finite or degenerate value, and telemetry whose ``time_boot_ms`` is not newer than
the last of its kind. Nothing dropped reaches the link's stored state.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from cinema_env.hardware.link import Drop

STALE_TIME_WINDOW_MS = 10_000
"""A telemetry timestamp older than the last one by less than this (ms) is a stale packet;
a larger jump back is an autopilot reboot and restarts the clock."""
SEQUENCE_WINDOW = 128
"""A sequence number counts as new when it is 1 .. 127 ahead of the last one (mod 256)."""
QUATERNION_NORM_TOLERANCE = 1e-2
"""A gimbal quaternion whose norm differs from 1 by more than this is degenerate."""
MAX_ANGLE_RAD = 2 * math.pi
"""An attitude angle beyond this magnitude is degenerate (MAVLink sends [-pi, pi])."""

_GIMBAL_STATUS = "GIMBAL_DEVICE_ATTITUDE_STATUS"
_SIGNATURE_ERROR = "Invalid signature"
"""pymavlink's reason on the bad-data message of a packet that fails the signature check."""


@dataclass(frozen=True)
class VehicleAddress:
    """The sender a link locked on to."""

    system: int
    component: int
    """The autopilot's component id (the sender of the locking heartbeat)."""
    address: tuple[str, int]
    """UDP (host, port) the vehicle's packets come from; the link replies there."""


def telemetry_problem(message: mavlink.MAVLink_message) -> str | None:
    """Why a telemetry message's values cannot be used (None: they can)."""
    kind = message.get_type()
    if kind == "LOCAL_POSITION_NED":
        values = [message.x, message.y, message.z, message.vx, message.vy, message.vz]
        if not all(math.isfinite(v) for v in values):
            return f"non-finite position or velocity {values}"
    elif kind == "ATTITUDE":
        angles = [message.roll, message.pitch, message.yaw]
        if not all(math.isfinite(a) and abs(a) <= MAX_ANGLE_RAD for a in angles):
            return f"non-finite or out-of-range attitude {angles}"
    elif kind == _GIMBAL_STATUS:
        q = list(message.q)
        if not all(math.isfinite(c) for c in q):
            return f"non-finite gimbal quaternion {q}"
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            return f"gimbal quaternion {q} of norm {norm:.3g}, not a unit quaternion"
    return None


class InboundFilter:
    """Lock-on, ordering and sanity checks of received messages; see the module docstring.

    Not thread-safe: the link's receive thread is its only caller.
    """

    def __init__(self, target_system: int | None = None) -> None:
        self.target_system = target_system
        self.vehicle: VehicleAddress | None = None
        self.gimbal_component: int | None = None
        self.dropped: collections.Counter[str] = collections.Counter()
        self.last_problem: str | None = None
        """The latest `Drop.INVALID` reason, for the log."""
        self._last_seq: dict[tuple[int, int], int] = {}
        self._last_stamp_ms: dict[str, int] = {}

    def drop(self, reason: Drop) -> bool:
        """Count one dropped packet; always False (what `accept` returns for it)."""
        self.dropped[reason.value] += 1
        return False

    def accept(self, message: mavlink.MAVLink_message, address: tuple[str, int]) -> bool:
        """True when `message`, received from UDP `address`, is the locked vehicle's, in order,
        sane and fresh; otherwise count why and return False."""
        if isinstance(message, mavlink.MAVLink_bad_data):
            reason = getattr(message, "reason", "")
            return self.drop(Drop.BAD_SIGNATURE if reason == _SIGNATURE_ERROR else Drop.UNDECODABLE)
        system, component = message.get_srcSystem(), message.get_srcComponent()
        if self.vehicle is None and not self._lock_on(message, address):
            return self.drop(Drop.FOREIGN)
        vehicle = self.vehicle
        assert vehicle is not None
        if address != vehicle.address or system != vehicle.system:
            return self.drop(Drop.FOREIGN)
        if not self._component_read(message.get_type(), component):
            return self.drop(Drop.OTHER_COMPONENT)
        seq, last = message.get_seq(), self._last_seq.get((system, component))
        if last is not None and not 0 < (seq - last) % 256 < SEQUENCE_WINDOW:
            return self.drop(Drop.REPEATED)
        self._last_seq[(system, component)] = seq
        problem = telemetry_problem(message)
        if problem is not None:
            self.last_problem = problem
            return self.drop(Drop.INVALID)
        stamp = getattr(message, "time_boot_ms", None)
        if stamp is not None and not self._fresh_stamp(message.get_type(), stamp):
            return self.drop(Drop.STALE)
        return True

    def telemetry_stamp_ms(self, kinds: tuple[str, ...]) -> int | None:
        """The oldest of the latest accepted ``time_boot_ms`` of `kinds` (None: one is missing)."""
        stamps = [self._last_stamp_ms.get(kind) for kind in kinds]
        return None if any(s is None for s in stamps) else min(s for s in stamps if s is not None)

    def _lock_on(self, message: mavlink.MAVLink_message, address: tuple[str, int]) -> bool:
        """Lock on to the sender of an autopilot heartbeat (of the target system, if set)."""
        if message.get_type() != "HEARTBEAT" or message.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        system = message.get_srcSystem()
        if self.target_system is not None and system != self.target_system:
            return False
        self.vehicle = VehicleAddress(system, message.get_srcComponent(), address)
        return True

    def _component_read(self, kind: str, component: int) -> bool:
        """The autopilot's messages, and gimbal status from the first component sending it."""
        assert self.vehicle is not None
        if kind == _GIMBAL_STATUS:
            if self.gimbal_component is None:
                self.gimbal_component = component
            return component == self.gimbal_component
        return component == self.vehicle.component

    def _fresh_stamp(self, kind: str, stamp_ms: int) -> bool:
        """False for telemetry older than (or as old as) the last of its kind."""
        last = self._last_stamp_ms.get(kind)
        if last is not None and 0 <= last - stamp_ms < STALE_TIME_WINDOW_MS:
            return False
        self._last_stamp_ms[kind] = stamp_ms
        return True
