"""A zooming drone's zoom on the wire: MAVLink SET_CAMERA_ZOOM bytes on a loopback socket and
through `vehicle_sim` with the runner (Parrot's zoom command through Olympe's encoder is in
tests/test_hardware_olympe.py)."""

from __future__ import annotations

import math
import socket
import time
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from cinema_env.hardware.camera_zoom import zoom_from_percent, zoom_percent
from cinema_env.scene import Scenario
from cinema_env.shotfile import load
from cinema_env.zoom import ZoomSpec
from controllers.heuristic import HeuristicPolicy
from tests.test_hardware_mavlink import lockstep_flight, make_link, start_pose, wait_for

CAMERA_MAX = (4096 / math.pi) / (428 / math.tan(math.radians(40.0)))
"""The Bebop 2 crop's largest zoom factor, by hand (`cinema_env.zoom`)."""


def zoom_commands(sock: socket.socket, mav: mavlink.MAVLink, wait_s: float) -> list:
    """Every SET_CAMERA_ZOOM COMMAND_LONG that reaches `sock` within `wait_s` seconds."""
    found, deadline = [], time.monotonic() + wait_s
    while time.monotonic() < deadline:
        try:
            data, _ = sock.recvfrom(65535)
        except BlockingIOError:
            time.sleep(0.01)
            continue
        for message in mav.parse_buffer(data) or []:
            if (message.get_type() == "COMMAND_LONG"
                    and message.command == mavlink.MAV_CMD_SET_CAMERA_ZOOM):
                found.append(message)
    return found


def test_set_camera_zoom_bytes_carry_the_range_percentage_to_the_camera() -> None:
    link = make_link()
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.setblocking(False)
    mav = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    try:
        heartbeat = mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, mavlink.MAV_STATE_ACTIVE
        )
        vehicle.sendto(bytes(heartbeat.pack(mav)), ("127.0.0.1", link.port))
        assert wait_for(lambda: link.status().connected, 5)
        link.send_zoom(2.0)
        (command,) = zoom_commands(vehicle, mav, 0.5)
        assert (command.target_system, command.target_component) == (1, 100)
        assert command.param1 == mavlink.ZOOM_TYPE_RANGE
        assert command.param2 == pytest.approx(100 * (2.0 - 1) / (CAMERA_MAX - 1), rel=1e-6)
        link.send_zoom(2.0)
        link.send_zoom(2.0005)  # 0.03 % of the range: not a new level
        assert zoom_commands(vehicle, mav, 0.3) == []
        link.send_zoom(5.0)  # beyond the camera: its largest zoom
        (command,) = zoom_commands(vehicle, mav, 0.5)
        assert command.param2 == pytest.approx(100.0)
    finally:
        link.close()
        vehicle.close()
    with pytest.raises(ValueError, match="finite"):
        zoom_percent(math.nan)
    assert zoom_from_percent(zoom_percent(1.7)) == pytest.approx(1.7)


class ZoomingHeuristic:
    """The heuristic's piloting with a constant zoom-in rate (a seventh action entry)."""

    def __init__(self, scenario: Scenario, rate: float) -> None:
        self.heuristic, self.rate = HeuristicPolicy(scenario), rate

    def reset(self, seed: int | None = None) -> None:
        self.heuristic.reset(seed)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {a: np.append(v, self.rate).astype(np.float32)
                for a, v in self.heuristic.act(observations).items()}


def test_the_runner_integrates_the_zoom_and_the_vehicle_gets_every_level() -> None:
    base = load("dolly")
    zoom = ZoomSpec(min_factor=1.0, max_factor=2.0, rate_per_s=0.6, start_factor=1.0)
    scenario = replace(base, duration_s=1.0,
                       drones=(replace(base.drones[0], zoom=zoom),))
    rate = 0.5
    runner, log, (summary,), _ = lockstep_flight(
        scenario, ZoomingHeuristic(scenario, rate), [start_pose(scenario)]  # type: ignore[arg-type]
    )
    assert log.ended_by == "duration"
    steps = round(scenario.duration_s * scenario.control_hz)
    expected = 1.0 + steps * rate * zoom.rate_per_s / scenario.control_hz
    assert runner.zoom.factors[0] == pytest.approx(expected)
    levels = summary["zoom_percent"]
    assert isinstance(levels, list) and levels[0] == 0.0  # the start factor at reset
    assert np.all(np.diff(levels) > 0)  # one fresh level per step, rising
    assert len(levels) >= steps - 1
    assert zoom_from_percent(levels[-1]) == pytest.approx(expected, abs=0.03)
