"""Every drone's theta* and observation row in one C call each (`observation_native.c`).

`NativeObservations` owns the arrays the C code reads and writes, so a step only fills them in
place and makes two calls: `closest_thetas` (VirtualRail.closest_theta near the previous theta*
for every drone) and `rows` (`cinema_env.observation.observation_rows` for every drone, plus
each rail's frame at theta*, which the reward reuses; the rails' solver windows are refitted
here only when the C code finds a drone's quantised theta* changed). Both give the same numbers
as the Python code (tests/test_perf_equivalence.py compares them); `NativeObservations.create`
returns None where the library does not build, and the env keeps the Python path.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cinema_env.costs import TARGET_SIZE
from cinema_env.observation import (
    LOOKAHEAD_M,
    RAIL_WINDOW_AHEAD_M,
    RAIL_WINDOW_BEHIND_M,
    ObservationLayout,
)
from cinema_env.rails import RAIL_PARAM_SIZE, SAMPLE_SPACING_M, WINDOW_QUANTUM_M, VirtualRail
from cinema_env.symbolic import compiled_library

_FOLDER = Path(__file__).parent
_SOURCES = ("observation_native.c", "rails_native.c")
_CONFIG = (
    "drones", "size", "own", "subjects_start", "subjects_size", "rail_start", "closest",
    "contour", "params", "framing", "others_start", "ahead",
)
"""The integer table's entries, in the order of the C code's C_* enum."""
_BUFFERS = (
    "own", "estimates", "thetas", "betas", "params", "framing", "ahead", "relative", "points",
    "tangents", "lookahead", "rows", "positions", "near", "windows", "stale",
)
"""The buffer table's arrays, in the order of the C code's B_* enum."""
OWN_SIZE = 11
"""position, velocity, attitude, gimbal: the layout's leading fields."""


@functools.cache
def _library() -> ctypes.CDLL | None:
    library = compiled_library(
        "observation_native", {name: (_FOLDER / name).read_text() for name in _SOURCES},
        "observation_native.c", ("-O2", "-shared", "-fPIC", "-ffp-contract=off"),
        libraries=("-lm",),
    )
    if library is None:
        return None
    try:
        loaded = ctypes.CDLL(str(library))
    except OSError:
        return None
    loaded.cinema_team_closest_theta.restype = None
    loaded.cinema_team_closest_theta.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_double] * 2
    loaded.cinema_observation_rows.restype = ctypes.c_int
    loaded.cinema_observation_rows.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_double] * 2
    return loaded


class NativeObservations:
    """The C observation code bound to arrays for `layout.n_drones` drones.

    Inputs, filled in place by the caller: `own` (M, 11) position, velocity, attitude, gimbal
    (as observed, noise included); `positions` (M, 3) the drones' true positions (world, m),
    which are the others' positions in each row; `estimates` (6K,) the subjects' Kalman states
    (world); `thetas` (M,) theta* (m; `closest_thetas` writes it); `betas` (M,) and `framing`
    (M, TARGET_SIZE K) the shots' (after every edit); the rails through `set_rails`. Outputs:
    `points`, `tangents` (M, 3) and `lookahead` (M, 3 len(LOOKAHEAD_M)), VirtualRail.frame at
    theta*, and the rows returned by `rows`.
    """

    def __init__(self, library: ctypes.CDLL, layout: ObservationLayout) -> None:
        m, k = layout.n_drones, layout.n_subjects
        s = layout.slices
        self._library = library
        self.own = np.zeros((m, OWN_SIZE))
        self.estimates = np.zeros(6 * k)
        self.thetas = np.zeros(m)
        self.betas = np.zeros(m)
        self.framing = np.zeros((m, TARGET_SIZE * k))
        self.positions = np.zeros((m, 3))
        self.points = np.zeros((m, 3))
        self.tangents = np.zeros((m, 3))
        self.lookahead = np.zeros((m, 3 * len(LOOKAHEAD_M)))
        self._params = np.zeros((m, RAIL_PARAM_SIZE))
        self._rows = np.zeros((m, layout.size), dtype=np.float32)
        self._near = np.zeros(m)
        self._windows = np.full(m, np.nan)
        """Per drone the quantised theta* its `_params` row was fitted at (NaN: none yet)."""
        self._stale = np.zeros(m)
        arrays = {
            "own": self.own, "estimates": self.estimates, "thetas": self.thetas,
            "betas": self.betas, "params": self._params, "framing": self.framing,
            "ahead": np.array(LOOKAHEAD_M, dtype=float),
            "relative": layout.relative_axis.astype(float), "points": self.points,
            "tangents": self.tangents, "lookahead": self.lookahead, "rows": self._rows,
            "positions": self.positions, "near": self._near, "windows": self._windows,
            "stale": self._stale,
        }
        self._arrays = arrays
        """Every array the C code is given, kept alive with its address."""
        self._buffers = np.array([arrays[name].ctypes.data for name in _BUFFERS], dtype=np.uintp)
        config = {
            "drones": m, "size": layout.size, "own": OWN_SIZE,
            "subjects_start": s["subjects"].start, "subjects_size": 6 * k,
            "rail_start": s["rail_progress"].start, "closest": s["rail_closest"].start,
            "contour": s["rail_contour_error"].start, "params": RAIL_PARAM_SIZE,
            "framing": TARGET_SIZE * k, "others_start": s["others"].start,
            "ahead": len(LOOKAHEAD_M),
        }
        self._config = np.array([config[name] for name in _CONFIG], dtype=np.int64)
        self._tables = np.zeros((m, 4), dtype=np.int64)
        self._scalars = np.zeros((m, 2))
        self._rails: tuple[VirtualRail, ...] = ()
        self._addresses = tuple(
            a.ctypes.data for a in (self._config, self._buffers, self._tables, self._scalars)
        )

    @classmethod
    def create(cls, layout: ObservationLayout) -> NativeObservations | None:
        """The C code for `layout`, or None where its library does not build or load."""
        library = _library()
        return None if library is None else cls(library, layout)

    def set_rails(self, rails: Sequence[VirtualRail]) -> None:
        """Every drone's rail (kept alive here while its tables are in use)."""
        self._rails = tuple(rails)
        self._windows[:] = np.nan
        for j, rail in enumerate(self._rails):
            self._tables[j] = (*rail.native_tables(), rail.sample_count)
            self._scalars[j] = (rail.knot_spacing, rail.length)

    def closest_thetas(self, positions: np.ndarray, near: np.ndarray, window_m: float
                       ) -> np.ndarray:
        """theta* (M,) of positions (M, 3) (world, m) within `window_m` of `near` (M,) (m),
        as VirtualRail.closest_theta(position, near, window_m) gives it; also kept in
        `thetas` for `rows`."""
        self.positions[:] = positions
        self._near[:] = near
        self._library.cinema_team_closest_theta(*self._addresses, window_m, SAMPLE_SPACING_M)
        return self.thetas.copy()

    def rows(self, time_remaining_s: float) -> np.ndarray:
        """Every drone's float32 observation (M, size) at `thetas`, a new array."""
        while self._library.cinema_observation_rows(
            *self._addresses, time_remaining_s, WINDOW_QUANTUM_M
        ):
            for j in np.flatnonzero(self._stale).tolist():
                self._params[j] = self._rails[j].solver_parameters(
                    float(self.thetas[j]), RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M
                )
            self._stale[:] = 0.0
        return self._rows.copy()
