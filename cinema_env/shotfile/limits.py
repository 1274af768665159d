"""Size and range limits of scenario files, enforced before any expensive work.

The loader (`cinema_env.shotfile.loader`) checks the file's size, its YAML nesting depth and the
number of values it expands to (aliases counted at every use) before building anything; the
schema (`cinema_env.shotfile.schema`) bounds list lengths, rates, durations and magnitudes.
Every limit is far above what a shot needs (the library's largest file is a few kB, its longest
rail a dozen points) and low enough that a file within them loads in well under a second and the
env it makes allocates at most a few MB. docs/scenarios.md lists them for users.
"""

from __future__ import annotations

MAX_FILE_BYTES = 256 * 1024
"""A scenario file's size (bytes)."""
MAX_DEPTH = 32
"""Nesting depth of YAML collections (a rail is 3 levels below the top: drones, shot, rail)."""
MAX_VALUES = 100_000
"""Values (scalars, lists, mappings) of the whole file, each alias counted as often as used:
an alias bomb ("billion laughs") is refused here, before it is expanded."""
MAX_RAIL_POINTS = 1_000
"""Points of one virtual rail (a drone's or a rail change's)."""
MAX_RAIL_LENGTH_M = 500.0
"""Length of one rail's polyline (m): a rail is sampled every 5 cm when it is built."""
MAX_TOTAL_RAIL_LENGTH_M = 5_000.0
"""Summed polyline length of every rail of the file, the drones' and the rail changes' (m)."""
MAX_WAYPOINTS = 1_000
"""Waypoints of one scripted walk."""
MAX_DRONES = 16
MAX_ACTORS = 32
MAX_OBSTACLES = 100
"""Obstacles (a house counts once; random walkers test every wall of every obstacle per step)."""
MAX_EVENTS = 1_000
MAX_FRAMING_TARGETS = MAX_ACTORS
"""Framing targets of one shot or framing change."""
MAX_NAME_CHARS = 200
MAX_DESCRIPTION_CHARS = 10_000
MAX_CONTROL_HZ = 1_000.0
MIN_CONTROL_HZ = 1.0
MAX_PHYSICS_HZ = 10_000.0
MAX_DURATION_S = 3_600.0
MAX_ACTOR_SPEED_M_S = 50.0
"""An actor's walking speed (m/s): a random walk moves in steps of 5 cm."""
MAX_MAGNITUDE = 1e6
"""Largest absolute value of any number in a file (positions in m, speeds in m/s, weights,
pixels, degrees, times in s); NaN and infinities are refused separately."""
MAX_INTEGER_DIGITS = 18
"""Digits of an integer literal (Python refuses to parse very long ones: that is refused first)."""
