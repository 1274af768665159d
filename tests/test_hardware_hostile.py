"""Hostile telemetry and senders on the MAVLink link: poisoned values, a spoofer on a second
local socket, MAVLink 2 signing. Real MAVLink bytes over UDP on 127.0.0.1 (pymavlink's
encoder), against `cinema_env.hardware.vehicle_sim` in its own process; the safety checks'
pure functions with hand-computed cases.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from cinema_env.hardware import frames
from cinema_env.hardware.autopilot import PX4
from cinema_env.hardware.link import DroneTelemetry, Drop, LinkLostError
from cinema_env.hardware.mavlink_inbound import InboundFilter, VehicleAddress, telemetry_problem
from cinema_env.hardware.mavlink_signing import enable_signing, parse_signing_key
from cinema_env.hardware.safety import (
    HOVER_INPUT,
    SafetyConfig,
    clamp_input,
    outside_fence,
    telemetry_fault,
)
from cinema_env.model import DEFAULT_PARAMS, U_GIMBAL_PITCH_RATE, U_GIMBAL_YAW_RATE
from cinema_env.scene import FlightVolume
from scenarios import cli
from tests.test_hardware_mavlink import commands_received, make_link, vehicle, wait_for

KEY_HEX = "a5" * 16 + "0f" * 16
OTHER_KEY = bytes(range(32))


class Spoofer:
    """A second local sender claiming the vehicle's system id 1 (autopilot component): a
    heartbeat saying armed in OFFBOARD and a position 100 m off, at 100 Hz, with fresh sequence
    numbers and timestamps far ahead of the vehicle's, from its own UDP socket."""

    def __init__(self, link_port: int, key: bytes | None = None, ahead_s: float = 0.0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = ("127.0.0.1", link_port)
        self.mav = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
        if key is not None:
            enable_signing(self.mav, key)
            self.mav.signing.timestamp += int(ahead_s * 100_000)  # 10 us units
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def send(self, message: mavlink.MAVLink_message) -> None:
        self.sock.sendto(bytes(message.pack(self.mav)), self.target)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sent += 1

    def _run(self) -> None:
        stamp = 10_000_000
        while not self._stop.wait(0.01):
            stamp += 10
            self.send(self.mav.heartbeat_encode(
                mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                PX4.control_mode.custom_mode, mavlink.MAV_STATE_ACTIVE,
            ))
            self.send(self.mav.local_position_ned_encode(stamp, 100.0, 100.0, -50.0, 0, 0, 0))

    def received(self) -> int:
        """Datagrams the link sent to the spoofer."""
        count = 0
        while True:
            try:
                self.sock.recvfrom(65535)
            except BlockingIOError:
                return count
            count += 1

    @contextmanager
    def running(self) -> Iterator[Spoofer]:
        self._thread.start()
        try:
            yield self
        finally:
            self._stop.set()
            self._thread.join(timeout=5)

    def close(self) -> None:
        self.sock.close()


# -- poisoned telemetry -----------------------------------------------------------------------


def test_poisoned_telemetry_is_dropped_counted_and_never_reaches_the_setpoints() -> None:
    link = make_link()
    with vehicle(link, (3.0, -1.0, 2.0, 0.4, 0.2), "--misbehave") as sim:
        link.open(timeout_s=20)
        assert wait_for(lambda: link.telemetry() is not None, 5)
        link.take_control()
        link.send_input(np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0]))  # yaw left 0.3 rad/s
        sent_s = time.monotonic()
        deadline = sent_s + 20.0
        # At least five bursts of five poisoned packets (one burst every tenth vehicle tick).
        while link.status().dropped.get(Drop.INVALID, 0) < 25 and time.monotonic() < deadline:
            time.sleep(0.02)
            telemetry = link.telemetry()
            assert telemetry is not None and telemetry.is_finite()
            assert telemetry.position == pytest.approx([3.0, -1.0, 2.0], abs=0.05)
        status = link.status()
        assert status.dropped[Drop.INVALID] >= 25
        assert status.dropped[Drop.UNDECODABLE] >= 5  # the garbage and the broken CRC
        assert status.in_control
        yaw, flown_s = link.telemetry().attitude[2], time.monotonic() - sent_s  # type: ignore[union-attr]
        link.close()
        summary = sim.summary()
    # The setpoints stayed finite: the vehicle turned as commanded and its state is finite.
    assert np.all(np.isfinite(summary["state"]))  # type: ignore[arg-type]
    assert frames.wrap_angle(yaw - 0.4 - 0.3 * flown_s) == pytest.approx(0.0, abs=0.2)


def _message(encode: str, *fields: object) -> mavlink.MAVLink_message:
    """A message decoded from the bytes pymavlink's encoder packs (what the link receives)."""
    mav = mavlink.MAVLink(None, 1, 1)
    data = getattr(mav, encode)(*fields).pack(mav)
    return mavlink.MAVLink(None, 2, 2).parse_buffer(data)[0]


def test_telemetry_problem_names_non_finite_and_degenerate_values() -> None:
    nan, inf = math.nan, math.inf
    assert telemetry_problem(_message("local_position_ned_encode", 1, 1, 2, 3, 0, 0, 0)) is None
    assert "position" in telemetry_problem(  # type: ignore[operator]
        _message("local_position_ned_encode", 1, 1, nan, 3, 0, 0, 0)
    )
    assert telemetry_problem(_message("local_position_ned_encode", 1, 1, 2, 3, 0, -inf, 0))
    assert telemetry_problem(_message("attitude_encode", 1, 0.1, -0.2, 3.0, 0, 0, 0)) is None
    assert telemetry_problem(_message("attitude_encode", 1, 0.1, -0.2, nan, 0, 0, 0))
    assert telemetry_problem(_message("attitude_encode", 1, 0.1, 7.0, 0.0, 0, 0, 0))  # > 2 pi

    def gimbal(q: list[float]) -> mavlink.MAVLink_message:
        return _message("gimbal_device_attitude_status_encode", 0, 0, 1, 0, q, nan, nan, nan, 0)

    half = math.sqrt(0.5)
    assert telemetry_problem(gimbal([half, 0.0, half, 0.0])) is None  # unit: accepted
    assert "norm 0" in telemetry_problem(gimbal([0.0, 0.0, 0.0, 0.0]))  # type: ignore[operator]
    assert "norm 0.5" in telemetry_problem(gimbal([0.5, 0.0, 0.0, 0.0]))  # type: ignore[operator]
    assert "non-finite" in telemetry_problem(gimbal([nan, 0, 0, 1]))  # type: ignore[operator]


def _telemetry(position: list[float], attitude: list[float] | None = None) -> DroneTelemetry:
    return DroneTelemetry(
        np.array(position), np.zeros(3), np.array(attitude or [0.0, 0.0, 0.0]), np.zeros(2),
        received_s=100.0,
    )


def test_safety_checks_treat_non_finite_values_as_breaches() -> None:
    fence = FlightVolume((-1.0, -2.0, 0.0), (1.0, 2.0, 3.0))
    assert not outside_fence(np.array([0.4, 1.4, 2.4]), fence, 0.5)
    assert outside_fence(np.array([0.6, 0.0, 1.0]), fence, 0.5)  # 0.6 > 1 - 0.5
    for bad in (math.nan, math.inf, -math.inf):
        assert outside_fence(np.array([0.0, bad, 1.0]), fence, 0.0)
    config = SafetyConfig(fence=fence)

    def kind(telemetry: DroneTelemetry, now_s: float) -> str | None:
        fault = telemetry_fault(telemetry, now_s, config)
        return None if fault is None else fault[0]

    assert kind(_telemetry([0.0, 0.0, 1.0]), 100.2) is None
    assert kind(_telemetry([0.0, 0.0, 1.0]), 101.0) == "stale_telemetry"  # 1 s > 0.5 s
    assert kind(_telemetry([0.0, 0.0, 1.0], [0.0, 0.0, math.nan]), 100.1) == "invalid_telemetry"
    assert kind(_telemetry([math.nan, 0.0, 1.0]), 100.1) == "invalid_telemetry"
    assert kind(_telemetry([5.0, 0.0, 1.0]), 100.1) == "geofence"
    stamp_nan = DroneTelemetry(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2), math.nan)
    assert kind(stamp_nan, 100.0) == "stale_telemetry"
    detail = telemetry_fault(_telemetry([0.0, math.inf, 1.0]), 100.1, config)
    assert detail is not None and "inf" in detail[1]


def test_clamp_input_holds_hover_for_non_finite_input_and_stops_an_unknown_gimbal() -> None:
    assert np.array_equal(clamp_input(np.array([0.1, math.nan, 0, 0, 0, 0]), None), HOVER_INPUT)
    assert np.array_equal(clamp_input(np.array([math.inf, 0, 0, 0, 0, 0]), None), HOVER_INPUT)
    u = np.array([0.2, 0.0, 0.0, 0.0, 0.3, -0.3])
    out = clamp_input(u, np.array([math.nan, 0.1]))
    assert out[U_GIMBAL_PITCH_RATE] == 0.0 and out[U_GIMBAL_YAW_RATE] == pytest.approx(-0.3)
    assert out[0] == pytest.approx(min(0.2, DEFAULT_PARAMS.input_scale[0]))


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("watchdog_s", math.nan, "watchdog_s"),
        ("telemetry_timeout_s", 0.0, "telemetry_timeout_s"),
        ("fence_margin_m", -1.0, "fence_margin_m"),
        ("fence_margin_m", 50.0, "leaves no room"),
    ],
)
def test_safety_config_names_a_bad_threshold(field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SafetyConfig(**{field: value})  # type: ignore[arg-type]


# -- lock-on ----------------------------------------------------------------------------------


def test_inbound_filter_locks_on_and_counts_every_reason() -> None:
    vehicle_addr, other_addr = ("127.0.0.1", 5000), ("127.0.0.1", 5001)
    autopilot = mavlink.MAVLink(None, 7, mavlink.MAV_COMP_ID_AUTOPILOT1)
    camera = mavlink.MAVLink(None, 7, mavlink.MAV_COMP_ID_CAMERA)
    gimbals = [mavlink.MAVLink(None, 7, c) for c in (mavlink.MAV_COMP_ID_GIMBAL, 155)]
    decoder = mavlink.MAVLink(None, 245, 191)

    def packet(mav: mavlink.MAVLink, encode: str, *fields: object) -> mavlink.MAVLink_message:
        data = getattr(mav, encode)(*fields).pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return decoder.parse_buffer(data)[0]

    def heartbeat(mav: mavlink.MAVLink, autopilot_kind: int) -> mavlink.MAVLink_message:
        return packet(mav, "heartbeat_encode", mavlink.MAV_TYPE_QUADROTOR, autopilot_kind, 0, 0, 0)

    def gimbal(mav: mavlink.MAVLink, stamp: int) -> mavlink.MAVLink_message:
        return packet(mav, "gimbal_device_attitude_status_encode", 0, 0, stamp, 0,
                      [1.0, 0.0, 0.0, 0.0], math.nan, math.nan, math.nan, 0)

    inbound = InboundFilter(target_system=7)
    other_system = mavlink.MAVLink(None, 8, 1)
    assert not inbound.accept(heartbeat(other_system, mavlink.MAV_AUTOPILOT_PX4), vehicle_addr)
    assert not inbound.accept(heartbeat(camera, mavlink.MAV_AUTOPILOT_INVALID), vehicle_addr)
    assert inbound.vehicle is None  # neither the wrong system nor a non-autopilot locks on
    assert inbound.accept(heartbeat(autopilot, mavlink.MAV_AUTOPILOT_PX4), vehicle_addr)
    assert inbound.vehicle == VehicleAddress(7, mavlink.MAV_COMP_ID_AUTOPILOT1, vehicle_addr)
    # The same system and component from another address is another sender.
    spoof = mavlink.MAVLink(None, 7, mavlink.MAV_COMP_ID_AUTOPILOT1)
    assert not inbound.accept(heartbeat(spoof, mavlink.MAV_AUTOPILOT_PX4), other_addr)
    assert not inbound.accept(heartbeat(camera, mavlink.MAV_AUTOPILOT_INVALID), vehicle_addr)
    assert inbound.accept(gimbal(gimbals[0], 100), vehicle_addr)  # the first gimbal is read
    assert not inbound.accept(gimbal(gimbals[1], 200), vehicle_addr)  # a second one is not
    assert not inbound.accept(gimbal(gimbals[0], 100), vehicle_addr)  # not newer: stale
    position = packet(autopilot, "local_position_ned_encode", 10, 1.0, 2.0, -3.0, 0, 0, 0)
    assert inbound.accept(position, vehicle_addr)
    assert not inbound.accept(position, vehicle_addr)  # the same sequence number again
    nan_yaw = packet(autopilot, "attitude_encode", 20, 0.0, 0.0, math.nan, 0, 0, 0)
    assert not inbound.accept(nan_yaw, vehicle_addr) and "attitude" in str(inbound.last_problem)
    assert not inbound.accept(mavlink.MAVLink_bad_data(b"xx", "bad CRC"), vehicle_addr)
    assert dict(inbound.dropped) == {
        Drop.FOREIGN: 3, Drop.OTHER_COMPONENT: 2, Drop.STALE: 1, Drop.REPEATED: 1,
        Drop.INVALID: 1, Drop.UNDECODABLE: 1,
    }
    assert inbound.telemetry_stamp_ms(("GIMBAL_DEVICE_ATTITUDE_STATUS", "LOCAL_POSITION_NED")) == 10



def test_a_second_sender_spoofing_the_system_id_is_ignored_and_counted() -> None:
    link = make_link()
    spoofer = Spoofer(link.port)
    try:
        with vehicle(link, (1.0, 2.0, 2.0, 0.0, 0.0)) as sim:
            link.open(timeout_s=20)
            assert wait_for(lambda: link.telemetry() is not None, 5)
            with spoofer.running():
                time.sleep(0.3)
                assert not link.status().armed  # the spoofer's "armed" heartbeat is ignored
                link.take_control()
                for _ in range(40):
                    time.sleep(0.02)
                    position = link.telemetry().position  # type: ignore[union-attr]
                    assert position == pytest.approx([1.0, 2.0, 2.0], abs=0.1)
                sent = spoofer.sent
                dropped = link.status().dropped[Drop.FOREIGN]
                link.stop()
            summary = sim.summary()
        assert dropped >= sent - 2  # all of it, but for the packets still in flight
        assert sent > 50
        assert spoofer.received() == 0  # no heartbeat, setpoint or command went its way
    finally:
        spoofer.close()
    commands = commands_received(summary)
    assert mavlink.MAV_CMD_NAV_LAND in commands and mavlink.MAV_CMD_COMPONENT_ARM_DISARM in commands
    assert not summary["armed"]


# -- signing ----------------------------------------------------------------------------------


def test_signed_link_and_vehicle_fly_and_ignore_an_unsigned_or_wrongly_signed_spoofer(
    tmp_path: Path,
) -> None:
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY_HEX + "\n")
    link = make_link(signing_key=parse_signing_key(str(key_file)))
    # The wrongly signed packets' timestamps are a day ahead: were they recorded before the
    # signature check (as pymavlink alone does), every genuine packet would look replayed.
    unsigned, wrong_key = Spoofer(link.port), Spoofer(link.port, OTHER_KEY, ahead_s=86_400)
    try:
        # The spoofers speak first: without signing the link would lock on to them.
        with unsigned.running(), wrong_key.running():
            time.sleep(0.3)
            with vehicle(link, (0.0, 0.0, 2.0, 0.0, 0.0), "--signing-key", KEY_HEX) as sim:
                link.open(timeout_s=20)
                assert wait_for(lambda: link.telemetry() is not None, 5)
                link.take_control()
                link.send_input(np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
                assert wait_for(lambda: link.telemetry().position[2] > 2.3, 5)  # type: ignore[union-attr]
                # An unsigned land command straight to the vehicle is refused there too.
                unsigned.sock.sendto(
                    bytes(unsigned.mav.command_long_encode(
                        1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0
                    ).pack(unsigned.mav)),
                    ("127.0.0.1", sim.port),
                )
                time.sleep(0.2)
                assert link.status().in_control
                sent = unsigned.sent + wrong_key.sent - 1  # less the land command
                dropped = link.status().dropped
                link.close()
                summary = sim.summary()
        assert dropped[Drop.BAD_SIGNATURE] >= sent - 4  # all, but for those still in flight
        # Refused before the lock-on, so never candidates: the only packets dropped as foreign
        # are the vehicle's first four telemetry messages, sent before its first heartbeat.
        assert dropped.get(Drop.FOREIGN, 0) <= 4
    finally:
        unsigned.close()
        wrong_key.close()
    assert mavlink.MAV_CMD_NAV_LAND not in commands_received(summary)
    assert summary["received"]["SET_ATTITUDE_TARGET"] > 20  # type: ignore[index]


def test_a_signed_link_never_connects_to_an_unsigned_vehicle() -> None:
    link = make_link(signing_key=bytes.fromhex(KEY_HEX))
    with vehicle(link):
        with pytest.raises(LinkLostError, match="no heartbeat"):
            link.open(timeout_s=1.5)
        assert link.status().dropped[Drop.BAD_SIGNATURE] > 10
        assert link.telemetry() is None
    link.close()


def test_parse_signing_key_reads_hex_a_hex_file_or_raw_bytes(tmp_path: Path) -> None:
    key = bytes.fromhex(KEY_HEX)
    assert parse_signing_key(KEY_HEX) == key
    assert parse_signing_key(KEY_HEX.upper()) == key
    (tmp_path / "hex").write_text(f"  {KEY_HEX}\n")
    (tmp_path / "raw").write_bytes(key)
    (tmp_path / "short").write_bytes(key[:20])
    assert parse_signing_key(str(tmp_path / "hex")) == key
    assert parse_signing_key(str(tmp_path / "raw")) == key
    with pytest.raises(ValueError, match="holds 20 bytes"):
        parse_signing_key(str(tmp_path / "short"))
    with pytest.raises(ValueError, match="'abc' is neither 64 hex digits nor a readable file"):
        parse_signing_key("abc")


def test_cinema_fly_refuses_a_bad_signing_key_and_a_bad_fence_margin(
    capfd: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["fly", "dolly", "--mavlink-port", "14540", "--signing-key", "zz"]) == 2
    assert "'zz' is neither 64 hex digits" in capfd.readouterr().err
    assert cli.main(["fly", "dolly", "--mavlink-port", "14540", "--fence-margin", "nan"]) == 2
    assert "fence_margin_m" in capfd.readouterr().err
