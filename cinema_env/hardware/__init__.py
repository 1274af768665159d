"""Links to real drones that take the env's actions, and a runner with the env's shape.

- `cinema_env.hardware.runner.HardwareRunner`: observations in, normalised actions out, per
  drone, built by the env's own shot pipeline (`cinema_env.shot_tracker.ShotTracker`).
- `link.Link`: what a runner needs from one drone; `mavlink.MavlinkLink` (PX4 / ArduPilot,
  needs the ``hardware`` extra: pymavlink), `parrot.ParrotLink` (needs Parrot's Olympe).
- `safety.SafeLink`: watchdog, geofence, limits, emergency landing and dry run around any link.
- `subjects.MocapSubjects`: subject positions pushed in by a motion-capture client.
- `vehicle_sim`: a MAVLink vehicle simulator process (the test peer).

Nothing heavy is imported here: import the submodule you need.
"""
