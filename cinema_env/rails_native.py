"""theta* (eq. 4) in C: `rails_native.c`, built once by `cinema_env.symbolic.compiled_library`.

`VirtualRail.closest_theta` calls it through ctypes when it builds (a C compiler is found and
the native-code cache is not "off"), else runs the same search in Python; both return the
same double (tests/test_rails.py compares them).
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


@functools.cache
def native_closest_theta() -> CFuncPtr | None:
    """The C function ``cinema_closest_theta`` (see `rails_native.c` for its arguments), or
    None where it does not build or load."""
    arguments = [
        ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
        ctypes.c_int, *([ctypes.c_double] * 6),
    ]
    library = open_library(
        compiled_library(
            "rails_native", {"rails_native.c": _SOURCE.read_text()}, "rails_native.c",
            ("-O2", *SHARED_LIBRARY_FLAGS),
        ),
        {"cinema_closest_theta": (ctypes.c_double, arguments)},
    )
    return None if library is None else library.cinema_closest_theta
