"""theta* (eq. 4) and the rail frames in C: `rails_native.c`, built once by
`cinema_env.symbolic.compiled_library`.

`VirtualRail.closest_theta` calls ``cinema_closest_theta`` through ctypes when it builds (a C
compiler is found and the native-code cache is not "off"), else runs the same search in
Python; the step kernel calls ``cinema_rail_advance`` and ``cinema_rail_frames`` (or
``cinema_rail_step``, both in one call) for the whole team, whose Python reference is
`VirtualRail.closest_theta`, `VirtualRail.frame` and `VirtualRail.solver_parameters`' window
key. Every table the C code indexes is named here
and written into the header it includes (`tables_header`), never kept in step by hand.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import TYPE_CHECKING

from cinema_env.symbolic import SHARED_LIBRARY_FLAGS, compiled_library, open_library

if TYPE_CHECKING:
    from _ctypes import CFuncPtr

_SOURCE = Path(__file__).with_name("rails_native.c")

RAIL_CONFIG = ("drones", "state", "ahead")
"""The integer table: drone count M, state size, look-ahead count."""
RAIL_BUFFERS = (
    "states", "thetas", "theta_dots", "left_volume", "volume", "constants", "dt_powers", "ahead",
    "points", "tangents", "lookahead", "windows", "stale",
)
"""The address table: the step kernel's arrays of these names (`cinema_env.team_arrays`)."""
RAIL_CONSTANTS = ("window", "sample_spacing", "quantum")
"""The ``constants`` array: theta*'s search window, the sample spacing and the solver-window
quantum (m)."""
RAIL_TABLE = ("samples", "knots", "coefficients", "count")
"""Per rail, `VirtualRail.native_tables`' addresses and its sample count."""
RAIL_SCALARS = ("spacing", "length")
"""Per rail, its knot spacing and length (m)."""


def tables_header() -> str:
    """The C enums of the tables above (C_*, B_*, K_*, T_*, S_* with a *_SIZE each)."""
    lines = []
    for prefix, names in (("C", RAIL_CONFIG), ("B", RAIL_BUFFERS), ("K", RAIL_CONSTANTS),
                          ("T", RAIL_TABLE), ("S", RAIL_SCALARS)):
        entries = ", ".join(f"{prefix}_{name.upper()}" for name in (*names, "size"))
        lines.append(f"enum {{ {entries} }};")
    return "\n".join(lines) + "\n"


@functools.cache
def rail_library() -> ctypes.CDLL | None:
    """The library of `rails_native.c` with its functions' signatures set, or None where it
    does not build or load."""
    address = ctypes.c_void_p
    newton = [address, ctypes.c_int, ctypes.c_int, address, address, ctypes.c_int,
              *([ctypes.c_double] * 6)]
    return open_library(
        compiled_library(
            "rails_native",
            {"rails_native.c": _SOURCE.read_text(), "rails_native_tables.h": tables_header()},
            "rails_native.c", ("-O2", *SHARED_LIBRARY_FLAGS), libraries=("-lm",),
        ),
        {
            "cinema_closest_theta": (ctypes.c_double, newton),
            "cinema_rail_advance": (None, [address] * 4),
            "cinema_rail_frames": (ctypes.c_int, [address] * 4),
            "cinema_rail_step": (ctypes.c_int, [address] * 4),
        },
    )


@functools.cache
def native_closest_theta() -> CFuncPtr | None:
    """The C function ``cinema_closest_theta`` (see `rails_native.c` for its arguments), or
    None where it does not build or load."""
    library = rail_library()
    return None if library is None else library.cinema_closest_theta
