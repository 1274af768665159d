"""`ParrotLink` against Parrot's real Olympe (the ``parrot`` extra), no drone needed.

Olympe pins protobuf 3.19.4, which cannot share a venv with the ``rl`` extra, so this file runs
in ``.venv-parrot`` (``python3 quickstart.py test-parrot``) and is skipped in the main venv.
Commands are built by `ParrotLink` with Olympe's message classes, encoded by Olympe's ARSDK
encoder (the C library in its wheel) and decoded back; the drone's events are encoded the same
way and handed to a real `olympe.Drone` through its receive callback (where events off the
wire enter), so telemetry goes through Olympe's own decoding and state store.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

olympe = pytest.importorskip(
    "olympe", reason="Olympe is in the parrot extra's own venv: python3 quickstart.py test-parrot"
)
od = pytest.importorskip("olympe_deps")

from olympe.enums import gimbal as gimbal_enums  # noqa: E402
from olympe.messages import gimbal  # noqa: E402
from olympe.messages.ardrone3 import Piloting, PilotingSettings, SpeedSettings  # noqa: E402
from olympe.messages.ardrone3.PilotingState import AttitudeChanged, SpeedChanged  # noqa: E402

from cinema_env import shotfile  # noqa: E402
from cinema_env.hardware.link import Drop  # noqa: E402
from cinema_env.hardware.parrot import ParrotLink  # noqa: E402
from cinema_env.hardware.runner import HardwareRunner  # noqa: E402
from cinema_env.hardware.safety import SafeLink, SafetyConfig  # noqa: E402
from cinema_env.hardware.subjects import MocapSubjects  # noqa: E402
from cinema_env.model import DEFAULT_PARAMS  # noqa: E402
from controllers.heuristic import HeuristicPolicy  # noqa: E402


def encode(message: Any, args: dict[str, Any]) -> Any:
    """Olympe's ARSDK encoding of `message` with `args` (a ctypes arsdk_cmd)."""
    argv = message._encode_args(message._argsmap_from_args(**args))
    command = od.struct_arsdk_cmd()
    result = od.arsdk_cmd_enc_argv(
        ctypes.pointer(command), message.arsdk_desc, argv._length_, argv
    )
    assert result == 0
    return command


def wire(expectation: Any) -> tuple[str, dict[str, Any]]:
    """A command the link built, through Olympe's encoder and decoder: (name, decoded args)."""
    message = expectation.command_message
    command = encode(message, dict(expectation.command_args))
    assert command.id == message.id
    result, values = message._decode_args(ctypes.pointer(command))
    assert result == 0
    return message.fullName, dict(zip(message.args_name, values, strict=True))


def deliver(drone: Any, message: Any, **args: Any) -> None:
    """An event from the drone, encoded by Olympe and received by `drone` as off the wire."""
    command = encode(message, args)
    drone._recv_cmd_cb(None, ctypes.pointer(command), None)


@pytest.fixture
def link() -> Iterator[ParrotLink]:
    parrot = ParrotLink("10.202.0.1", dry_run=True)
    yield parrot
    parrot.stop()


def test_commands_are_olympe_messages_that_encode_to_the_model_limits(link: ParrotLink) -> None:
    link.take_control()
    # u as fractions of the model's limits (1 m/s, 20 deg, 20 deg, 100 deg/s, 45 deg/s, 45 deg/s):
    # climb half, roll right half, pitch nose-up a quarter, yaw left half, gimbal down half.
    fractions = np.array([0.5, 0.5, -0.25, 0.5, 0.5, 0.0])
    link.send_input(fractions * DEFAULT_PARAMS.input_scale)
    sent = [wire(e) for e in link.would_send]
    names = [name for name, _ in sent]
    assert names == [
        PilotingSettings.MaxTilt.fullName, SpeedSettings.MaxVerticalSpeed.fullName,
        SpeedSettings.MaxRotationSpeed.fullName, gimbal.set_max_speed.fullName,
        Piloting.TakeOff.fullName, Piloting.PCMD.fullName, gimbal.set_target.fullName,
    ]
    args = dict(sent)
    assert args[PilotingSettings.MaxTilt.fullName]["current"] == pytest.approx(20.0)
    assert args[SpeedSettings.MaxVerticalSpeed.fullName]["current"] == pytest.approx(1.0)
    assert args[SpeedSettings.MaxRotationSpeed.fullName]["current"] == pytest.approx(100.0)
    assert args[gimbal.set_max_speed.fullName]["pitch"] == pytest.approx(45.0)
    pcmd = args[Piloting.PCMD.fullName]
    # PCMD: roll right +, pitch forward (nose down) +, yaw clockwise +, gaz up +, in percent.
    assert (pcmd["flag"], pcmd["roll"], pcmd["pitch"], pcmd["yaw"], pcmd["gaz"]) == (
        1, 50, -25, -50, 50,
    )
    target = args[gimbal.set_target.fullName]
    assert target["control_mode"] == gimbal_enums.control_mode.velocity
    assert target["pitch_frame_of_reference"] == gimbal_enums.frame_of_reference.relative
    assert target["pitch"] == pytest.approx(-0.5)  # Parrot's pitch is up-positive


def test_telemetry_comes_from_olympes_state_of_the_drones_events(link: ParrotLink) -> None:
    drone = link._drone
    assert link.telemetry() is None  # no event yet
    assert link.push_position(np.array([1.0, 2.0, 3.0]))
    assert link.telemetry() is None
    deliver(drone, AttitudeChanged, roll=0.1, pitch=-0.2, yaw=0.3)  # NED/FRD, rad
    deliver(drone, SpeedChanged, speedX=1.0, speedY=2.0, speedZ=-0.5)  # north, east, down
    assert link.telemetry() is None  # no gimbal attitude yet
    deliver(
        drone, gimbal.attitude, gimbal_id=0, yaw_frame_of_reference="none",
        pitch_frame_of_reference="relative", roll_frame_of_reference="none",
        yaw_relative=0.0, pitch_relative=-30.0, roll_relative=0.0,
        yaw_absolute=0.0, pitch_absolute=-30.0, roll_absolute=0.0, list_flags=[],
    )
    telemetry = link.telemetry()
    assert telemetry is not None
    assert telemetry.position == pytest.approx([1.0, 2.0, 3.0])
    # ENU velocity (east, north, up) of NED (1, 2, -0.5).
    assert telemetry.velocity == pytest.approx([2.0, 1.0, 0.5], abs=1e-6)
    # Same attitude in ENU/FLU: roll, -pitch, pi/2 - yaw (float32 on the wire).
    assert telemetry.attitude == pytest.approx([0.1, 0.2, math.pi / 2 - 0.3], abs=1e-6)
    assert telemetry.gimbal == pytest.approx([math.radians(30.0), 0.0], abs=1e-6)  # 30 deg down

    deliver(drone, AttitudeChanged, roll=0.1, pitch=math.nan, yaw=0.3)
    assert link.telemetry() is None  # a non-finite state is never handed on
    assert not link.push_position(np.array([math.inf, 0.0, 0.0]))
    assert link.status().dropped == {Drop.INVALID: 1}


def test_runner_flies_a_parrot_link_in_dry_run_with_encodable_commands(link: ParrotLink) -> None:
    scenario = shotfile.load("dolly")
    drone = link._drone
    start = scenario.drones[0]
    link.push_position(np.array(start.start_position))
    deliver(drone, AttitudeChanged, roll=0.0, pitch=0.0, yaw=math.pi / 2 - start.start_yaw_rad)
    deliver(drone, SpeedChanged, speedX=0.0, speedY=0.0, speedZ=0.0)
    deliver(
        drone, gimbal.attitude, gimbal_id=0, yaw_frame_of_reference="none",
        pitch_frame_of_reference="relative", roll_frame_of_reference="none",
        yaw_relative=0.0, pitch_relative=-math.degrees(start.start_gimbal_pitch_rad),
        roll_relative=0.0, yaw_absolute=0.0, pitch_absolute=0.0, roll_absolute=0.0,
        list_flags=[],
    )
    subjects = MocapSubjects(len(scenario.actors))
    subjects.push(0, np.array(scenario.actors[0].motion.waypoints[0], dtype=float))  # type: ignore[union-attr]
    safe = SafeLink(link, SafetyConfig(fence=scenario.flight_volume, telemetry_timeout_s=30))
    runner = HardwareRunner(scenario, {"drone_0": safe}, subjects, telemetry_timeout_s=30)
    safe.take_control()
    policy = HeuristicPolicy(scenario)
    observations, _ = runner.reset()
    for _ in range(3):
        link.push_position(np.array(start.start_position))
        observations, infos = runner.step(policy.act(observations))
    assert infos["drone_0"]["state"][:3] == pytest.approx(start.start_position)
    sent = [wire(e) for e in link.would_send]
    pcmds = [args for name, args in sent if name == Piloting.PCMD.fullName]
    assert len(pcmds) == 3
    assert all(-100 <= p[k] <= 100 for p in pcmds for k in ("roll", "pitch", "yaw", "gaz"))
    safe.stop()
