"""MAVLink link, safety layer and runner against `cinema_env.hardware.vehicle_sim`, a separate
process speaking MAVLink 2 over UDP on 127.0.0.1 (free ports picked by the OS).

Every wait is bounded; the vehicle integrates in wall-clock time, so thresholds leave room for
a loaded machine.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from cinema_env import shotfile
from cinema_env.actors import WaypointWalker
from cinema_env.camera import BEBOP2_INTRINSICS
from cinema_env.hardware.autopilot import ARDUPILOT, PX4
from cinema_env.hardware.link import DroneState, Drop, LinkLostError
from cinema_env.hardware.lockstep import LockstepClock
from cinema_env.hardware.mavlink import MavlinkConfig, MavlinkLink
from cinema_env.hardware.runner import HardwareRunner, RunLog, drone_arrays, measured_tracker
from cinema_env.hardware.safety import SafeLink, SafetyConfig
from cinema_env.hardware.subjects import MocapSubjects, ScriptedSubjects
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
        before = link.telemetry()
        start_ms = link.vehicle_time_ms()
        assert before is not None and start_ms is not None
        # Forward pitch 0.1 rad, climb 0.5 m/s, yaw left 0.3 rad/s, gimbal down 0.1 rad/s.
        link.send_input(np.array([0.5, 0.0, 0.1, 0.3, 0.1, 0.0]))
        # 1.5 s on the vehicle's own clock (time_boot_ms), not the wall clock: on a loaded
        # machine the simulated vehicle runs slower than real time.
        assert wait_for(lambda: (link.vehicle_time_ms() or 0) - start_ms >= 1500, 60)
        after = link.telemetry()
        end_ms = link.vehicle_time_ms()
        assert after is not None and end_ms is not None
        elapsed_s = (end_ms - start_ms) / 1000.0
        moved = after.position - before.position
        heading = np.array([math.cos(after.attitude[2]), math.sin(after.attitude[2])])
        # 0.5 m/s after a 0.25 s lag; 0.3 rad/s of yaw; 0.1 rad/s of gimbal pitch.
        assert moved[2] == pytest.approx(0.5 * (elapsed_s - 0.25), abs=0.3)
        assert float(moved[:2] @ heading) > 0.1  # forward along the heading
        assert after.attitude[2] - before.attitude[2] == pytest.approx(0.3 * elapsed_s, abs=0.15)
        assert after.gimbal[0] - before.gimbal[0] == pytest.approx(0.1 * elapsed_s, abs=0.05)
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
    start = start_pose(shotfile.load("dolly"))
    with vehicle_on_port(port, start) as sim:
        code = cli.main([
            "fly", "dolly", "--mavlink-port", str(port), "--policy", "heuristic",
            "--duration", "1.0", "--dry-run",
        ])
        summary = sim.summary()
    assert code == 0
    assert summary["received"] == {} and not summary["armed"]
    assert "would have sent" in caplog.text and "SET_ATTITUDE_TARGET" in caplog.text
    assert "drone_0: dropped packets" in caplog.text  # the per-drone drop counts are reported


# -- runner, closed loop ----------------------------------------------------------------------


def short_dolly(duration_s: float) -> Scenario:
    scenario = shotfile.load("dolly")
    return replace(scenario, duration_s=duration_s)


def walker(scenario: Scenario, actor: int = 0) -> WaypointWalker:
    spec = scenario.actors[actor]
    motion = spec.motion
    assert isinstance(motion, WaypointMotion)
    return WaypointWalker(
        np.asarray(motion.waypoints, dtype=float), motion.speeds_m_s, motion.pauses_s,
        loop=motion.loop, start_time_s=motion.start_time_s, height_m=spec.height_m / 2,
    )


def start_pose(scenario: Scenario, drone: int = 0) -> tuple[float, ...]:
    d = scenario.drones[drone]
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


def reference_run(
    scenario: Scenario, policy: MPCCPolicy
) -> tuple[list[float], dict[str, list[np.ndarray]]]:
    """The same policy on the same model in-process: every drone through discrete_step, the
    observations through the runner's shot tracker; times and each agent's states."""
    motions = [walker(scenario, k) for k in range(len(scenario.actors))]
    dt, tracker = 1.0 / scenario.control_hz, measured_tracker(scenario)
    xs = [hover_state(np.array(d.start_position), *start_pose(scenario, i)[3:])
          for i, d in enumerate(scenario.drones)]
    vzs = [0.0] * len(xs)

    def drone_states() -> list[DroneState]:
        return [DroneState(x[:3].copy(), np.array([x[3], x[4], vz]), x[5:8].copy(), x[8:].copy())
                for x, vz in zip(xs, vzs, strict=True)]

    def subjects(t: float) -> list[np.ndarray]:
        return [m.position_at(t) for m in motions]

    observations = tracker.reset_measured(*drone_arrays(drone_states()), subjects(0.0))
    policy.reset()
    times, states = [0.0], {a: [x.copy()] for a, x in zip(tracker.agents, xs, strict=True)}
    for k in range(1, round(scenario.duration_s / dt) + 1):
        actions = policy.act(observations)
        for i, agent in enumerate(tracker.agents):
            u = action_to_input(np.clip(actions[agent], -1, 1), DEFAULT_PARAMS)
            xs[i], vzs[i] = np.asarray(discrete_step(xs[i], u, dt)), float(u[0])
            states[agent].append(xs[i].copy())
        observations = tracker.update_measured(
            k * dt, *drone_arrays(drone_states()), subjects(k * dt)
        )
        times.append(k * dt)
    return times, states


def lockstep_flight(
    scenario: Scenario, policy: MPCCPolicy, starts: list[tuple[float, ...]],
) -> tuple[HardwareRunner, RunLog, list[dict[str, object]], dict[str, SafeLink]]:
    """Fly `policy` through one MAVLink link and one vehicle_sim --lockstep per drone, on one
    `LockstepClock`, subjects scripted at the clock's shot time; every vehicle's summary."""
    clock = LockstepClock()
    mavlinks = [make_link(setpoint_clock=clock) for _ in starts]
    clock.links = mavlinks
    # Wall-time thresholds measure the machine's load here, not the flight: lockstep stops the
    # vehicles while the policy computes.
    safety = SafetyConfig(fence=scenario.flight_volume, watchdog_s=30, telemetry_timeout_s=30)
    links = {f"drone_{i}": SafeLink(link, safety) for i, link in enumerate(mavlinks)}
    motions = [walker(scenario, k) for k in range(len(scenario.actors))]
    runner: HardwareRunner | None = None

    def shot_time() -> float:
        start = None if runner is None else runner.start_time_s
        return 0.0 if start is None else clock() - start

    subjects = ScriptedSubjects(lambda t: [m.position_at(t) for m in motions], shot_time)
    runner = HardwareRunner(
        scenario, links, subjects, ready_timeout_s=20, telemetry_timeout_s=30,
        clock=clock, wait_until=clock.wait_until,
    )
    with contextlib.ExitStack() as stack:
        sims = [stack.enter_context(vehicle(link, start, "--lockstep"))
                for link, start in zip(mavlinks, starts, strict=True)]
        for link in mavlinks:
            link.open(timeout_s=20)
        log = runner.run(policy)
        summaries = [sim.summary() for sim in sims]
    return runner, log, summaries, links


def test_mpcc_flies_the_dolly_shot_through_mavlink_like_in_process() -> None:
    scenario = short_dolly(5.0)
    # Lockstep: no solve-time budget either, or a solve slowed by load would change one run.
    policy = MPCCPolicy(scenario, solver="rti", solve_budget_s=math.inf)
    ref_times, ref_states = reference_run(scenario, policy)
    reference = shot_metrics(scenario, ref_times, ref_states["drone_0"])

    _, log, (summary,), links = lockstep_flight(scenario, policy, [start_pose(scenario)])
    hardware = shot_metrics(scenario, log.times_s, log.states["drone_0"])
    assert log.ended_by == "duration"
    # Lockstep: the same control ticks as the in-process run, none late, whatever the load.
    assert log.times_s == pytest.approx(ref_times, abs=1e-9)
    assert log.late_steps == 0
    assert not links["drone_0"].events  # no watchdog, no fence
    # The vehicle adds a 0.25 s climb-rate lag (PX4 thrust), tracks yaw with a P-law and sends
    # float32 telemetry; the reference has none of these. Measured (the same at a load of 5):
    # framing 4.27 px vs 4.25 px, contour 0.0461 m vs 0.0462 m, largest position gap 6 mm.
    assert hardware["framing_px"] == pytest.approx(reference["framing_px"], abs=1.0)
    assert hardware["contour_m"] == pytest.approx(reference["contour_m"], abs=0.01)
    gaps = [float(np.linalg.norm(h[:3] - r[:3]))
            for h, r in zip(log.states["drone_0"], ref_states["drone_0"], strict=True)]
    assert max(gaps) < 0.05
    assert mavlink.MAV_CMD_NAV_LAND in commands_received(summary)
    print("reference", reference, "hardware", hardware, "largest gap", max(gaps))


def test_two_vehicles_fly_the_house_shot_at_once_through_the_runner() -> None:
    scenario = replace(shotfile.load("house"), duration_s=4.0)
    policy = MPCCPolicy(scenario, solver="rti", solve_budget_s=math.inf)  # lockstep
    ref_times, ref_states = reference_run(scenario, policy)
    starts = [start_pose(scenario, i) for i in range(2)]
    runner, log, summaries, links = lockstep_flight(scenario, policy, starts)
    assert log.ended_by == "duration" and log.late_steps == 0
    assert len(log.times_s) == len(ref_times)
    for i, agent in enumerate(runner.possible_agents):
        states, reference = np.array(log.states[agent]), np.array(ref_states[agent])
        # Each vehicle started at its own drone's start and flew its own drone's inputs: it
        # stays with the same drone of the in-process run, far from the other one.
        assert states[0][:3] == pytest.approx(scenario.drones[i].start_position, abs=1e-4)
        gaps = np.linalg.norm(states[:, :3] - reference[:, :3], axis=1)
        other = np.array(ref_states[runner.possible_agents[1 - i]])
        to_other = np.linalg.norm(states[:, :3] - other[:, :3], axis=1)
        moved = float(np.linalg.norm(reference[-1, :3] - reference[0, :3]))
        print(agent, "largest gap", gaps.max(), "moved", moved, "nearest other", to_other.min())
        assert gaps.max() < 0.3  # measured 0.135 m (drone_0) and 0.076 m (drone_1)
        assert moved > 0.5  # the shot makes each drone move, so the match is not trivial
        assert to_other.min() > 1.0
        assert not links[agent].events
        assert log.dropped[agent].get(Drop.FOREIGN, 0) <= 4  # telemetry before the heartbeat
        summary = summaries[i]
        assert summary["received"]["SET_ATTITUDE_TARGET"] > len(ref_times)  # type: ignore[index]
        assert mavlink.MAV_CMD_NAV_LAND in commands_received(summary)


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
