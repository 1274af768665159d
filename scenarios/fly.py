"""Fly a shot on real drones over MAVLink (PX4 OFFBOARD / ArduPilot GUIDED_NOGPS).

    cinema fly dolly --mavlink-port 14540 --policy mpcc --dry-run

``--mavlink-port`` lists one UDP port per drone of the scenario, comma-separated, in drone order
(the link listens there, on ``--listen-host``, for the vehicle's or mavlink-router's packets).
The subjects are virtual: the scenario's scripted actor motion is played into `MocapSubjects` (a
rehearsal with imaginary actors); real actors need a motion-capture client in Python
(docs/hardware.md). Every drone is wrapped in `SafeLink` with the scenario's flight volume as
geofence. Ctrl-C lands every drone. ``--signing-key`` signs every packet (MAVLink 2 signing) and
refuses unsigned ones. At the end it logs, per drone, the packets its link dropped and why.
docs/hardware.md has the checklist.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from typing import TYPE_CHECKING

from scenarios.cli_options import CommandError, comma_list, int_at_least, require

if TYPE_CHECKING:
    from cinema_env.hardware.runner import HardwareRunner
    from cinema_env.hardware.subjects import MocapSubjects
    from cinema_env.scene import Scenario

_LOG = logging.getLogger("cinema.fly")

FLAVOR_NAMES = ("ardupilot", "px4")
"""The keys of `cinema_env.hardware.autopilot.FLAVORS`, here so that ``--help`` needs no
pymavlink or numpy (a test checks that both agree)."""


def _udp_port(text: str) -> int:
    """An argparse type: a UDP port to listen on, 1-65535."""
    port = int_at_least(1)(text)
    if port > 65535:
        raise argparse.ArgumentTypeError(f"must be <= 65535, got {port}")
    return port


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="library shot name or YAML path")
    parser.add_argument("--mavlink-port", type=comma_list(_udp_port, what="a UDP port"),
                        required=True,
                        help="comma-separated UDP ports to listen on, one per drone in order")
    parser.add_argument("--listen-host", default="127.0.0.1", help="address to listen on")
    parser.add_argument("--flavor", choices=FLAVOR_NAMES, default="px4", help="autopilot")
    parser.add_argument("--hover-thrust", type=float, default=0.5,
                        help="PX4 MPC_THR_HOVER of the vehicle (0..1)")
    parser.add_argument("--policy", choices=("mpcc", "heuristic"), default="mpcc",
                        help="the controller flying the drones")
    parser.add_argument("--duration", type=float, default=None, help="s (default: the shot's)")
    parser.add_argument("--fence-margin", type=float, default=0.5, help="m inside the volume")
    parser.add_argument("--watchdog", type=float, default=0.3, help="s without input: hover")
    parser.add_argument("--dry-run", action="store_true",
                        help="send nothing to the drones; log what would be sent")
    parser.add_argument("--signing-key", default=None, metavar="HEX_OR_FILE",
                        help="MAVLink 2 signing key: 64 hex digits, or a file holding them (or "
                             "32 raw bytes); every packet is signed and unsigned ones refused")


def _policy(name: str, scenario: Scenario) -> object:
    if name == "mpcc":
        from controllers.mpcc import MPCCPolicy

        return MPCCPolicy(scenario, solver="rti")
    from controllers.heuristic import HeuristicPolicy

    return HeuristicPolicy(scenario)


def _play_script(scenario: Scenario, subjects: MocapSubjects, runner: HardwareRunner,
                 stop: threading.Event) -> None:
    """Push the scripted actors' positions at 100 Hz, at the runner's shot time."""
    from cinema_env.env import make_actor_motion

    motions = [make_actor_motion(spec, scenario, seed=i) for i, spec in enumerate(scenario.actors)]
    shot_time = 0.0
    while not stop.wait(0.01):
        start = runner.start_time_s
        if start is not None:
            while shot_time < time.monotonic() - start:
                for motion in motions:
                    motion.step(0.01)
                shot_time += 0.01
        for k, motion in enumerate(motions):
            subjects.push(k, motion.position)


def run(args: argparse.Namespace) -> int:
    require(("pymavlink",), "cinema fly")
    from cinema_env.env import resolve_scenario
    from cinema_env.hardware.autopilot import FLAVORS, ThrustMap
    from cinema_env.hardware.mavlink import MavlinkConfig, MavlinkLink
    from cinema_env.hardware.mavlink_signing import parse_signing_key
    from cinema_env.hardware.runner import HardwareRunner
    from cinema_env.hardware.safety import SafeLink, SafetyConfig
    from cinema_env.hardware.subjects import MocapSubjects
    from cinema_env.observation import agent_names

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    try:
        scenario = resolve_scenario(args.scenario)
    except (ValueError, FileNotFoundError) as error:
        raise CommandError(str(error)) from None
    agents = agent_names(len(scenario.drones))
    if len(args.mavlink_port) != len(agents):
        raise CommandError(
            f"--mavlink-port: {scenario.name} has {len(agents)} drone(s), got "
            f"{len(args.mavlink_port)} port(s)"
        )
    try:
        safety = SafetyConfig(
            fence=scenario.flight_volume, fence_margin_m=args.fence_margin,
            watchdog_s=args.watchdog,
        )
        key = None if args.signing_key is None else parse_signing_key(args.signing_key)
    except ValueError as error:
        raise CommandError(str(error)) from None
    mavlinks = {
        agent: MavlinkLink(MavlinkConfig(
            listen_host=args.listen_host, listen_port=port, flavor=FLAVORS[args.flavor],
            thrust=ThrustMap(hover_thrust=args.hover_thrust), signing_key=key,
        ))
        for agent, port in zip(agents, args.mavlink_port, strict=True)
    }
    links = {a: SafeLink(m, safety, dry_run=args.dry_run) for a, m in mavlinks.items()}
    subjects = MocapSubjects(len(scenario.actors))
    runner = HardwareRunner(scenario, links, subjects)
    stop = threading.Event()
    threading.Thread(
        target=_play_script, args=(scenario, subjects, runner, stop), daemon=True
    ).start()
    try:
        log = runner.run(_policy(args.policy, scenario), args.duration)
    except KeyboardInterrupt:
        _LOG.warning("interrupted: every drone was told to land")
        return 130
    finally:
        stop.set()
    _LOG.info("shot ended by %s after %.1f s (%d late steps)", log.ended_by,
              log.times_s[-1], log.late_steps)
    for agent, dropped in log.dropped.items():
        _LOG.info("%s: dropped packets %s", agent, dropped or "none")
    if args.dry_run:
        for agent, mavlink_link in mavlinks.items():
            _LOG.info("%s dry run: would have sent %s", agent, dict(mavlink_link.would_send))
    return 0
