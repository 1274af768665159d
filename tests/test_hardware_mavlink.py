"""MAVLink link, safety layer and runner against `cinema_env.hardware.vehicle_sim`, a separate
process speaking MAVLink 2 over UDP on 127.0.0.1 (free ports picked by the OS).

Every wait is bounded; the vehicle integrates in wall-clock time, so thresholds leave room for
a loaded machine.
"""

from __future__ import annotations

import json
import logging
import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

import scenarios
from cinema_env.actors import WaypointWalker
from cinema_env.camera import BEBOP2_INTRINSICS
from cinema_env.hardware.autopilot import ARDUPILOT, PX4
from cinema_env.hardware.link import DroneState, LinkLostError
from cinema_env.hardware.mavlink import MavlinkConfig, MavlinkLink
from cinema_env.hardware.observer import ShotObserver
from cinema_env.hardware.runner import HardwareRunner
from cinema_env.hardware.safety import SafeLink, SafetyConfig
from cinema_env.hardware.subjects import MocapSubjects
from cinema_env.metrics import framing_geometry
from cinema_env.model import DEFAULT_PARAMS, action_to_input, discrete_step, hover_state
from cinema_env.rails import VirtualRail
from cinema_env.scene import FlightVolume, Scenario, WaypointMotion
from controllers.mpcc import MPCCPolicy
from scenarios import cli


class Vehicle:
    """A running vehicle_sim process; `summary()` stops it and returns its JSON report."""

    def __init__(self, process: subprocess.Popen[str], port: int) -> None:
        self.process, self.port = process, port
        self._summary: dict[str, object] | None = None

    def summary(self) -> dict[str, object]:
        if self._summary is None:
            self.process.terminate()
            out, _ = self.process.communicate(timeout=20)
            self._summary = json.loads(out.strip().splitlines()[-1])
        return self._summary


def vehicle(link: MavlinkLink, start: tuple[float, ...] = (0.0, 0.0, 2.0, 0.0, 0.0),
            *extra: str) -> AbstractContextManager[Vehicle]:
    return vehicle_on_port(link.port, start, *extra)


@contextmanager
def vehicle_on_port(port: int, start: tuple[float, ...], *extra: str) -> Iterator[Vehicle]:
    command = [
        sys.executable, "-m", "cinema_env.hardware.vehicle_sim", "--link-port", str(port),
        "--start", *(str(v) for v in start), "--max-duration-s", "90", "--land-speed", "3", *extra,
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline() if process.stdout else ""
        assert line.startswith("PORT "), line
        yield Vehicle(process, int(line.split()[1]))
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=20)


def make_link(**overrides: object) -> MavlinkLink:
    config = MavlinkConfig(listen_port=0, prestream_s=0.3, land_wait_s=5.0, **overrides)
    return MavlinkLink(config)


def wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


def commands_received(summary: dict[str, object]) -> list[int]:
    return [c for c, _ in summary["commands"]]  # type: ignore[union-attr]


# -- link -------------------------------------------------------------------------------------


def test_link_arms_in_offboard_and_the_vehicle_flies_the_commanded_input() -> None:
    link = make_link()
    with vehicle(link, (1.0, 2.0, 2.0, 0.5, 0.2)) as sim:
        link.open(timeout_s=20)
        assert wait_for(lambda: link.telemetry() is not None, 5)
        telemetry = link.telemetry()
        assert telemetry is not None
        # Telemetry arrives in the project's frames: ENU position, yaw from east, gimbal down.
        assert telemetry.position == pytest.approx([1.0, 2.0, 2.0], abs=1e-4)
        assert telemetry.attitude[2] == pytest.approx(0.5, abs=1e-4)
        assert telemetry.gimbal == pytest.approx([0.2, 0.0], abs=1e-4)
        status = link.status()
        assert status.connected and not status.armed and not status.in_control
        link.take_control()
        assert link.status().in_control
        # Forward pitch 0.1 rad, climb 0.5 m/s, yaw left 0.3 rad/s, gimbal down 0.1 rad/s.
        link.send_input(np.array([0.5, 0.0, 0.1, 0.3, 0.1, 0.0]))
        time.sleep(1.5)
        after = link.telemetry()
        assert after is not None
        moved = after.position - telemetry.position
        heading = np.array([math.cos(after.attitude[2]), math.sin(after.attitude[2])])
        assert moved[2] == pytest.approx(0.6, abs=0.3)  # 0.5 m/s after a 0.25 s lag
        assert float(moved[:2] @ heading) > 0.1  # forward along the heading
        assert after.attitude[2] - telemetry.attitude[2] == pytest.approx(0.45, abs=0.15)
        assert after.gimbal[0] - telemetry.gimbal[0] == pytest.approx(0.15, abs=0.05)
        assert after.attitude[1] == pytest.approx(0.1, abs=0.02)
        link.stop()
        summary = sim.summary()
    sent = commands_received(summary)
    assert sent[:3] == [
        mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    ]
    assert mavlink.MAV_CMD_NAV_LAND in sent
    assert summary["received"]["HEARTBEAT"] >= 1  # type: ignore[index]
    assert summary["received"]["SET_ATTITUDE_TARGET"] > 50  # type: ignore[index]
    assert summary["mode"] == PX4.land_mode.custom_mode
    assert not summary["armed"]  # landed and disarmed


def test_ardupilot_flavor_encodes_the_climb_rate_in_thrust() -> None:
    link = make_link(flavor=ARDUPILOT)
    with vehicle(link, (0.0, 0.0, 2.0, 0.0, 0.0), "--flavor", "ardupilot") as sim:
        link.open(timeout_s=20)
        assert wait_for(lambda: link.telemetry() is not None, 5)
        link.take_control()
        link.send_input(np.array([-0.8, 0.0, 0.0, 0.0, 0.0, 0.0]))
        assert wait_for(lambda: abs(link.telemetry().velocity[2] + 0.8) < 0.05, 3)  # type: ignore[union-attr]
        link.close()
        assert sim.summary()["mode"] == ARDUPILOT.control_mode.custom_mode


def test_garbage_bad_crc_old_timestamps_and_old_sequence_numbers_are_ignored() -> None:
    link = make_link()
    with vehicle(link, (3.0, -1.0, 2.0, 0.0, 0.0), "--misbehave") as sim:
        link.open(timeout_s=20)
        assert wait_for(lambda: link.telemetry() is not None, 5)
        positions = []
        for _ in range(60):  # 1.2 s: about six bursts of four bad packets
            time.sleep(0.02)
            telemetry = link.telemetry()
            assert telemetry is not None
            positions.append(telemetry.position)
        assert np.max(np.abs(np.array(positions) - [3.0, -1.0, 2.0])) < 1e-3
        assert link.status().ignored_packets >= 12
        assert link.status().connected
        # The vehicle survives garbage too.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(b"\xfd\x09garbage-not-mavlink", ("127.0.0.1", sim.port))
            sock.sendto(bytes(range(256)), ("127.0.0.1", sim.port))
        time.sleep(0.2)
        assert sim.process.poll() is None
        link.close()
        assert sim.summary()["bad_packets"] >= 1  # type: ignore[operator]


# -- safety -----------------------------------------------------------------------------------


def test_watchdog_levels_the_drone_and_a_dead_vehicle_is_detected() -> None:
    link = make_link(heartbeat_timeout_s=1.0)
    safe = SafeLink(link, SafetyConfig(watchdog_s=0.3))
    with vehicle(link) as sim:
        link.open(timeout_s=20)
        assert wait_for(lambda: link.telemetry() is not None, 5)
        safe.take_control()
        safe.send_input(np.array([0.0, 0.15, 0.15, 0.0, 0.0, 0.0]))
        assert wait_for(lambda: link.telemetry().attitude[1] > 0.1, 2)  # type: ignore[union-attr]
        # No further input: the watchdog commands a level hover.
        assert wait_for(lambda: any(e.kind == "watchdog" for e in safe.events), 2)
        assert wait_for(lambda: np.all(np.abs(link.telemetry().attitude[:2]) < 0.02), 2)  # type: ignore[union-attr]
        safe.send_input(np.zeros(6))
        assert safe.events[-1].kind == "resumed"
        sim.process.kill()
        sim.process.communicate(timeout=20)
        assert wait_for(lambda: not link.status().connected, 3)
    safe.stop()


def test_geofence_breach_makes_the_vehicle_land() -> None:
    link = make_link()
    fence = FlightVolume((-1.0, -1.0, 0.0), (0.6, 1.0, 4.0))
    safe = SafeLink(link, SafetyConfig(fence=fence))
    with vehicle(link) as sim:
        link.open(timeout_s=20)
        assert wait_for(lambda: link.telemetry() is not None, 5)
        safe.take_control()
        for _ in range(200):  # fly east (yaw 0, pitch forward) until the fence trips
            safe.send_input(np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0]))
            if safe.latched:
                break
            time.sleep(0.02)
        assert safe.latched == "geofence"
        assert wait_for(lambda: link.telemetry().position[2] < 1.0, 3)  # type: ignore[union-attr]
        assert wait_for(lambda: link.status().landing, 3)
        safe.stop()
        summary = sim.summary()
    assert mavlink.MAV_CMD_NAV_LAND in commands_received(summary)
    assert summary["state"][0] < 1.5  # type: ignore[index]  # braked near the fence


def test_cinema_fly_dry_run_flies_the_policy_but_sends_nothing(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.INFO)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # a free port for the CLI
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    start = start_pose(scenarios.load("dolly"))
    with vehicle_on_port(port, start) as sim:
        code = cli.main([
            "fly", "dolly", "--mavlink-port", str(port), "--policy", "heuristic",
            "--duration", "1.0", "--dry-run",
        ])
        summary = sim.summary()
    assert code == 0
    assert summary["received"] == {} and not summary["armed"]
    assert "would have sent" in caplog.text and "SET_ATTITUDE_TARGET" in caplog.text


# -- runner, closed loop ----------------------------------------------------------------------


def short_dolly(duration_s: float) -> Scenario:
    scenario = scenarios.load("dolly")
    return replace(scenario, duration_s=duration_s)


def walker(scenario: Scenario) -> WaypointWalker:
    spec = scenario.actors[0]
    motion = spec.motion
    assert isinstance(motion, WaypointMotion)
    return WaypointWalker(
        np.asarray(motion.waypoints, dtype=float), motion.speeds_m_s, motion.pauses_s,
        loop=motion.loop, start_time_s=motion.start_time_s, height_m=spec.height_m / 2,
    )


def start_pose(scenario: Scenario) -> tuple[float, ...]:
    d = scenario.drones[0]
    return (*d.start_position, d.start_yaw_rad, d.start_gimbal_pitch_rad)


def shot_metrics(
    scenario: Scenario, times_s: list[float], states: list[np.ndarray]
) -> dict[str, float]:
    """Mean framing error (px) against the true walker and mean contour error (m)."""
    motion, target = walker(scenario), scenario.drones[0].shot.framing[0]
    errors = []
    for t, x in zip(times_s, states, strict=True):
        subject = motion.position_at(t).reshape(3, 1)
        pixels = framing_geometry(x, subject, np.zeros((3, 0)), BEBOP2_INTRINSICS)[0]
        errors.append(float(np.linalg.norm(np.ravel(pixels) - target.pixel)))
    rail = VirtualRail(np.asarray(scenario.drones[0].shot.rail_points))
    contour = [float(np.linalg.norm(rail.point(rail.closest_theta(x[:3])) - x[:3])) for x in states]
    return {"framing_px": float(np.mean(errors)), "contour_m": float(np.mean(contour))}


def reference_run(scenario: Scenario, policy: MPCCPolicy) -> tuple[list[float], list[np.ndarray]]:
    """The same policy on the same model in-process: discrete_step through ShotObserver."""
    motion, dt = walker(scenario), 1.0 / scenario.control_hz
    x = hover_state(np.array(scenario.drones[0].start_position), *start_pose(scenario)[3:])
    vz, observer = 0.0, ShotObserver(scenario)

    def state() -> DroneState:
        return DroneState(x[:3].copy(), np.array([x[3], x[4], vz]), x[5:8].copy(), x[8:].copy())

    observations = observer.reset([state()], [motion.position_at(0.0)])
    policy.reset()
    times, states = [0.0], [x.copy()]
    for k in range(1, round(scenario.duration_s / dt) + 1):
        u = action_to_input(np.clip(policy.act(observations)["drone_0"], -1, 1), DEFAULT_PARAMS)
        x, vz = np.asarray(discrete_step(x, u, dt)), float(u[0])
        observations = observer.update(k * dt, [state()], [motion.position_at(k * dt)])
        times.append(k * dt)
        states.append(x.copy())
    return times, states


def test_mpcc_flies_the_dolly_shot_through_mavlink_like_in_process() -> None:
    scenario = short_dolly(5.0)
    policy = MPCCPolicy(scenario, solver="rti")
    ref_times, ref_states = reference_run(scenario, policy)
    reference = shot_metrics(scenario, ref_times, ref_states)

    link = make_link()
    safe = SafeLink(link, SafetyConfig(fence=scenario.flight_volume))
    subjects = MocapSubjects(1)
    runner = HardwareRunner(scenario, {"drone_0": safe}, subjects, ready_timeout_s=20)
    motion, stop = walker(scenario), threading.Event()

    def mocap() -> None:  # 100 Hz, positions at the runner's shot time
        for _ in range(3000):
            t0 = runner.start_time_s
            subjects.push(0, motion.position_at(0.0 if t0 is None else time.monotonic() - t0))
            if stop.wait(0.01):
                return

    feeder = threading.Thread(target=mocap, daemon=True)
    with vehicle(link, start_pose(scenario)) as sim:
        feeder.start()
        try:
            link.open(timeout_s=20)
            log = runner.run(policy)
        finally:
            stop.set()
            feeder.join(timeout=5)
        summary = sim.summary()
    hardware = shot_metrics(scenario, log.times_s, log.states["drone_0"])
    assert log.ended_by == "duration"
    assert len(log.times_s) == len(ref_times)
    assert log.late_steps < len(log.times_s) // 4
    assert not safe.events  # no watchdog, no fence
    # Tolerances: the vehicle adds a 0.25 s climb-rate lag, 20 ms attitude quantisation and
    # loop jitter; the reference has none.
    assert hardware["framing_px"] == pytest.approx(reference["framing_px"], abs=8.0)
    assert hardware["contour_m"] == pytest.approx(reference["contour_m"], abs=0.1)
    progress_hw = log.states["drone_0"][-1][:2] - log.states["drone_0"][0][:2]
    progress_ref = ref_states[-1][:2] - ref_states[0][:2]
    assert np.linalg.norm(progress_hw - progress_ref) < 0.5
    assert mavlink.MAV_CMD_NAV_LAND in commands_received(summary)
    print("reference", reference, "hardware", hardware, "late", log.late_steps)


class _Interrupting:
    """Wraps a policy and raises KeyboardInterrupt (as Ctrl-C would) at step `after`."""

    def __init__(self, policy: MPCCPolicy, after: int) -> None:
        self.policy, self.after, self.steps = policy, after, 0

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self.steps += 1
        if self.steps > self.after:
            raise KeyboardInterrupt
        return self.policy.act(observations)


class _FailingSolves:
    """The MPCC with every solve failing from reset on (its own failure injection), so its
    fallbacks pile up and `last_stats[agent].alarm` rises."""

    def __init__(self, policy: MPCCPolicy) -> None:
        self.policy = policy

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)
        self.policy.inject_failure("drone_0", steps=1000)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return self.policy.act(observations)

    @property
    def last_stats(self) -> dict[str, object]:
        return dict(self.policy.last_stats)


@pytest.mark.parametrize("trouble", ["ctrl-c", "alarm"])
def test_ctrl_c_and_the_mpcc_alarm_land_the_drone_and_close_the_link(trouble: str) -> None:
    scenario = short_dolly(4.0)
    mpcc = MPCCPolicy(scenario, solver="rti")
    policy = _Interrupting(mpcc, after=15) if trouble == "ctrl-c" else _FailingSolves(mpcc)
    link = make_link()
    safe = SafeLink(link, SafetyConfig(fence=scenario.flight_volume))
    subjects = MocapSubjects(1)
    subjects.push(0, walker(scenario).position_at(0.0))
    runner = HardwareRunner(scenario, {"drone_0": safe}, subjects, ready_timeout_s=20)
    with vehicle(link, start_pose(scenario)) as sim:
        link.open(timeout_s=20)
        if trouble == "ctrl-c":
            with pytest.raises(KeyboardInterrupt):
                runner.run(policy)
        else:
            log = runner.run(policy)
            assert log.ended_by == "alarm drone_0"
            assert safe.latched == "land requested"
        summary = sim.summary()
    assert mavlink.MAV_CMD_NAV_LAND in commands_received(summary)
    assert summary["mode"] == PX4.land_mode.custom_mode
    with pytest.raises(OSError):
        link._sock.getsockname()  # closed


def test_runner_raises_link_lost_when_telemetry_stops() -> None:
    scenario = short_dolly(4.0)
    link = make_link(heartbeat_timeout_s=1.0)
    subjects = MocapSubjects(1)
    subjects.push(0, walker(scenario).position_at(0.0))
    runner = HardwareRunner(scenario, {"drone_0": link}, subjects, ready_timeout_s=20)
    with vehicle(link, start_pose(scenario)) as sim:
        runner.reset()
        sim.process.kill()
        sim.process.communicate(timeout=20)
        with pytest.raises(LinkLostError):
            for _ in range(100):
                runner.step({"drone_0": np.zeros(6)})
    link.close()
