"""Virtual rails (paper section 3.4): smooth arc-length curves s(theta) through user points.

A rail is built from >= 2 distinct world points (ENU, m). A chord-length C^2 cubic spline
through them is re-parametrised by arc length and re-fitted as a C^2 cubic spline in theta, so
theta in [0, L] is metres along the rail and d theta / dt is a speed in m/s.

For a solver, `VirtualRail.local_parameters` packs the part of the rail the horizon can reach
into a fixed-size vector (`RAIL_PARAM_SIZE` numbers: a least-squares polynomial in theta of
degree `RAIL_POLY_DEGREE` per axis over a window, plus the window and L). `local_rail` evaluates
that vector symbolically, so a rail can be replaced while flying by passing new numbers to an
already built solver.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from cinema_env.rails_native import native_closest_theta
from cinema_env.symbolic import dual

RAIL_POLY_DEGREE = 7
RAIL_PARAM_SIZE = 3 + 3 * (RAIL_POLY_DEGREE + 1)
"""[window centre theta (m), window half-width (m), rail length L (m), then per axis x, y, z the
polynomial coefficients in tau = (theta - centre) / half-width, lowest order first]."""

_FIT_NODES = np.cos(np.pi * (np.arange(4 * RAIL_POLY_DEGREE) + 0.5) / (4 * RAIL_POLY_DEGREE))
_FIT_MATRIX = np.linalg.pinv(np.vander(_FIT_NODES, RAIL_POLY_DEGREE + 1, increasing=True))
"""Least-squares fit at Chebyshev nodes of [-1, 1], precomputed once."""
WINDOW_QUANTUM_M = 0.25
"""`solver_parameters` re-fits only when theta crosses a multiple of this (m)."""
SAMPLE_SPACING_M = 0.05
"""Spacing (m) of the samples that seed the theta* search (and bracket its Newton steps)."""
_QUADRATURE_PER_SEGMENT = 64
_MIN_POINT_SEPARATION_M = 1e-6


class RailError(ValueError):
    """A rail that cannot be built from the given points."""


class VirtualRail:
    """A C^2 curve s(theta), theta in [0, length] metres of arc length, through world points."""

    def __init__(self, points: np.ndarray) -> None:
        raw = np.asarray(points, dtype=float)
        if raw.ndim != 2 or raw.shape[1] != 3:
            raise RailError(f"rail points must be an (n, 3) array, got shape {raw.shape}")
        if not np.all(np.isfinite(raw)):
            raise RailError("rail points must be finite")
        keep = np.concatenate(
            [[True], np.linalg.norm(np.diff(raw, axis=0), axis=1) > _MIN_POINT_SEPARATION_M]
        )
        distinct = raw[keep]
        if len(distinct) < 2:
            raise RailError(f"a rail needs >= 2 distinct points, got {len(distinct)}")
        self.points = distinct
        chord = _chord_spline(distinct)
        self.length, theta_grid, chord_params = _arc_length_table(chord)
        n_samples = max(64, int(np.ceil(self.length / SAMPLE_SPACING_M)) + 1)
        self._theta_samples = np.linspace(0.0, self.length, n_samples)
        u_of_theta = np.interp(self._theta_samples, theta_grid, chord_params)
        self._samples = chord(u_of_theta)
        self._spline = CubicSpline(self._theta_samples, self._samples, bc_type="not-a-knot")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._window_cache: dict[tuple[float, float, float], np.ndarray] = {}
        self._knot_spacing = float(self._theta_samples[1])
        self._n_samples = n_samples
        self._n_pieces = n_samples - 1
        self._knots = self._theta_samples.tolist()
        self._coefficients = np.transpose(self._spline.c, (1, 2, 0)).tolist()
        """Per piece, per axis: the 4 polynomial coefficients, highest order first."""
        self._newton_coefficients = [
            tuple(v for c3, c2, c1, c0 in piece for v in (c3, c2, c1, c0, 3 * c3, 2 * c2, 6 * c3))
            for piece in self._coefficients
        ]
        """Per piece: for x, y, z in turn c3, c2, c1, c0 and the derivatives' 3 c3, 2 c2, 6 c3
        (the same products `_newton` would form)."""
        self._native: tuple[tuple[np.ndarray, ...], tuple[int, ...]] | None = None
        """For the C theta*, made on its first call: samples (n, 3), knots (n,) and Newton
        coefficients (n - 1, 21) as contiguous arrays, and their addresses in this process
        (so never pickled)."""

    def __getstate__(self) -> dict[str, object]:
        """Everything but the C theta*'s arrays and addresses (rebuilt on demand)."""
        return {**self.__dict__, "_native": None}

    def point(self, theta: float | np.ndarray) -> np.ndarray:
        """s(theta): world point(s) (3,) or (n, 3); theta is clamped to [0, L]."""
        if np.ndim(theta) == 0:
            return self._scalar(float(theta), 0)
        return self._spline(np.clip(theta, 0.0, self.length))

    def tangent(self, theta: float | np.ndarray) -> np.ndarray:
        """s'(theta) (3,) or (n, 3): unit length up to the fit's accuracy."""
        if np.ndim(theta) == 0:
            return self._scalar(float(theta), 1)
        return self._d1(np.clip(theta, 0.0, self.length))

    def curvature_vector(self, theta: float | np.ndarray) -> np.ndarray:
        """s''(theta) (3,) or (n, 3), 1/m."""
        if np.ndim(theta) == 0:
            return self._scalar(float(theta), 2)
        return self._d2(np.clip(theta, 0.0, self.length))

    def _scalar(self, theta: float, derivative: int) -> np.ndarray:
        """One evaluation of the spline's piece polynomial in plain floats (scipy's call costs
        tens of microseconds, this one about two)."""
        return np.array(self._piece(theta, derivative))

    def frame(self, theta: float, ahead_m: tuple[float, ...] = ()) -> list[float]:
        """s(theta), s'(theta), then s(theta + a) for each a in `ahead_m` (m), as one flat list
        of 6 + 3 len(ahead_m) plain floats (world, m; every theta clamped to [0, L])."""
        values = self._piece(theta, 0) + self._piece(theta, 1)
        for a in ahead_m:
            values += self._piece(theta + a, 0)
        return values

    def _piece(self, theta: float, derivative: int) -> list[float]:
        """s(theta), s'(theta) or s''(theta) (3,) in plain floats, theta clamped to [0, L]."""
        theta = min(max(theta, 0.0), self.length)
        i = min(int(theta / self._knot_spacing), self._n_pieces - 1)
        d = theta - self._knots[i]
        coefficients = self._coefficients[i]
        if derivative == 0:
            return [((c3 * d + c2) * d + c1) * d + c0 for c3, c2, c1, c0 in coefficients]
        if derivative == 1:
            return [(3.0 * c3 * d + 2.0 * c2) * d + c1 for c3, c2, c1, _ in coefficients]
        return [6.0 * c3 * d + 2.0 * c2 for c3, c2, _, _ in coefficients]

    def native_tables(self) -> tuple[int, int, int]:
        """Addresses, in this process, of the tables the C code reads (made on the first call
        and kept with the rail): samples (n, 3), knots (n,) and Newton coefficients
        (n - 1, 21), contiguous float64; n is `sample_count`."""
        if self._native is None:
            tables = tuple(
                np.ascontiguousarray(a, dtype=float)
                for a in (self._samples, self._theta_samples, self._newton_coefficients)
            )
            self._native = tables, tuple(a.ctypes.data for a in tables)
        samples, knots, coefficients = self._native[1]
        return samples, knots, coefficients

    @property
    def sample_count(self) -> int:
        """Number of samples (and knots) of the spline in theta."""
        return self._n_samples

    @property
    def knot_spacing(self) -> float:
        """Spacing (m) of the spline's knots in theta."""
        return self._knot_spacing

    def errors(self, position: np.ndarray, theta: float) -> tuple[float, float]:
        """Lag and contour error (m) of a world position (3,) against s(theta) (eq. 5)."""
        return lag_contour_errors(self.point(theta), self.tangent(theta), position)

    def closest_theta(
        self, position: np.ndarray, near: float | None = None, window_m: float | None = None
    ) -> float:
        """theta* = argmin ||s(theta) - p|| (eq. 4), optionally searched near a previous theta.

        A dense sample search seeds a few Newton steps on (s - p) . s' = 0.
        """
        p = np.asarray(position, dtype=float)
        lo_index, hi_index = 0, self._n_samples
        if near is not None and window_m is not None:
            lo_index = max(0, int((near - window_m) / self._knot_spacing))
            hi_index = min(hi_index, int((near + window_m) / self._knot_spacing) + 2)
            if lo_index >= hi_index:
                lo_index, hi_index = 0, self._n_samples
        native = native_closest_theta()
        if native is not None:
            samples, knots, coefficients = self.native_tables()
            px, py, pz = p.tolist()
            return native(
                samples, lo_index, hi_index, knots, coefficients, self._n_pieces,
                self._knot_spacing, self.length, SAMPLE_SPACING_M, px, py, pz,
            )
        offsets = self._samples[lo_index:hi_index] - p
        nearest = lo_index + int(np.einsum("ij,ij->i", offsets, offsets).argmin())
        best = self._knots[nearest]
        return self._newton(p.tolist(), best, best - 2 * SAMPLE_SPACING_M,
                            best + 2 * SAMPLE_SPACING_M)

    def _newton(self, p: list[float], theta: float, lo: float, hi: float) -> float:
        """Newton steps on g(theta) = (s - p) . s' within [lo, hi] ∩ [0, L], in plain floats."""
        lo, hi = max(lo, 0.0), min(hi, self.length)
        px, py, pz = p
        spacing, last_piece, knots = self._knot_spacing, self._n_pieces - 1, self._knots
        coefficients = self._newton_coefficients
        for _ in range(8):
            i = min(int(theta / spacing), last_piece)
            d = theta - knots[i]
            (a3, a2, a1, a0, a3x3, a2x2, a3x6, b3, b2, b1, b0, b3x3, b2x2, b3x6,
             c3, c2, c1, c0, c3x3, c2x2, c3x6) = coefficients[i]
            rx = ((a3 * d + a2) * d + a1) * d + a0 - px
            ry = ((b3 * d + b2) * d + b1) * d + b0 - py
            rz = ((c3 * d + c2) * d + c1) * d + c0 - pz
            tx = (a3x3 * d + a2x2) * d + a1
            ty = (b3x3 * d + b2x2) * d + b1
            tz = (c3x3 * d + c2x2) * d + c1
            grad = rx * tx + ry * ty + rz * tz
            hess = (
                tx * tx + ty * ty + tz * tz
                + rx * (a3x6 * d + a2x2)
                + ry * (b3x6 * d + b2x2)
                + rz * (c3x6 * d + c2x2)
            )
            if hess <= 1e-9:
                break
            step = grad / hess
            clamped = min(max(theta - step, lo), hi)
            # A bound that holds theta where it was is a fixed point: later steps repeat.
            if abs(step) < 1e-9 or clamped == theta:
                return clamped
            theta = clamped
        return theta

    def translated(self, offset: np.ndarray) -> VirtualRail:
        """The same rail moved by a world offset (3,)."""
        return VirtualRail(self.points + np.asarray(offset, dtype=float))

    def local_parameters(
        self, theta_center: float, behind_m: float = 1.0, ahead_m: float = 4.0
    ) -> np.ndarray:
        """Fixed-size solver parameters (RAIL_PARAM_SIZE,) describing s(theta) near a theta.

        The window [theta_center - behind_m, theta_center + ahead_m] (clipped to [0, L]) is
        fitted by least squares at Chebyshev nodes; outside [0, L] the fit extrapolates, but
        the solver keeps 0 <= theta <= L.
        """
        lo = max(0.0, theta_center - behind_m)
        hi = min(self.length, theta_center + ahead_m)
        if hi - lo < 1e-3:
            lo, hi = max(0.0, hi - 1e-3), max(hi, 1e-3)
        center, half = (lo + hi) / 2, (hi - lo) / 2
        coeffs = _FIT_MATRIX @ self.point(center + half * _FIT_NODES)
        return np.concatenate([[center, half, self.length], coeffs.T.ravel()])

    def solver_parameters(self, theta: float, behind_m: float, ahead_m: float) -> np.ndarray:
        """`local_parameters` for a window that moves in steps of 0.25 m of progress.

        The window is [q - behind_m, q + ahead_m] with q the quantised theta, so theta is
        always inside it; results are cached, which keeps per-step observations cheap.
        """
        q = round(float(theta) / WINDOW_QUANTUM_M) * WINDOW_QUANTUM_M
        key = (q, behind_m, ahead_m)
        cached = self._window_cache.get(key)
        if cached is None:
            cached = self.local_parameters(q, behind_m + WINDOW_QUANTUM_M, ahead_m)
            self._window_cache[key] = cached
        return cached


def _chord_spline(points: np.ndarray) -> CubicSpline:
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    params = np.concatenate([[0.0], np.cumsum(chords)])
    bc: Literal["natural", "not-a-knot"] = "natural" if len(points) > 2 else "not-a-knot"
    return CubicSpline(params, points, bc_type=bc)


def _arc_length_table(chord: CubicSpline) -> tuple[float, np.ndarray, np.ndarray]:
    """Arc length as a function of the chord parameter on a fine grid (Gauss-Legendre)."""
    knots = chord.x
    pieces_of_grid = [
        np.linspace(a, b, _QUADRATURE_PER_SEGMENT, endpoint=False)
        for a, b in zip(knots[:-1], knots[1:], strict=True)
    ]
    grid = np.concatenate([*pieces_of_grid, [knots[-1]]])
    gl_nodes, gl_weights = np.polynomial.legendre.leggauss(6)
    a, b = grid[:-1, None], grid[1:, None]
    mid, half = (a + b) / 2, (b - a) / 2
    speed = np.linalg.norm(chord(mid + half * gl_nodes, 1), axis=-1)
    pieces = np.sum(speed * gl_weights, axis=1) * half[:, 0]
    cumulative = np.concatenate([[0.0], np.cumsum(pieces)])
    return float(cumulative[-1]), cumulative, grid


@dual
def lag_contour_vector(
    rail_point: ca.SX, rail_tangent: ca.SX, position: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Lag error e_l = r.n (m) and the contour vector r - e_l n (3,) of eq. 5, r = s - p."""
    r = rail_point - position
    n = rail_tangent / ca.norm_2(rail_tangent)
    lag = ca.dot(r, n)
    return lag, r - lag * n


@dual
def lag_contour_errors(
    rail_point: ca.SX, rail_tangent: ca.SX, position: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Lag and contour error (m) of eq. 5: r = s - p, n = s'/|s'|, e_l = r.n, e_c = |r - e_l n|."""
    lag, contour_vector = lag_contour_vector(rail_point, rail_tangent, position)
    return lag, ca.norm_2(contour_vector)


@dual
def local_rail(params: ca.SX, theta: ca.SX) -> tuple[ca.SX, ca.SX]:
    """s(theta) (3,) and s'(theta) (3,) from `local_parameters` output (RAIL_PARAM_SIZE,)."""
    center, half = params[0], params[1]
    tau = (theta - center) / half
    point, derivative = [], []
    for axis in range(3):
        c = params[3 + axis * (RAIL_POLY_DEGREE + 1) : 3 + (axis + 1) * (RAIL_POLY_DEGREE + 1)]
        value = c[RAIL_POLY_DEGREE]
        slope = RAIL_POLY_DEGREE * c[RAIL_POLY_DEGREE]
        for k in range(RAIL_POLY_DEGREE - 1, -1, -1):
            value = value * tau + c[k]
            if k >= 1:
                slope = slope * tau + k * c[k]
        point.append(value)
        derivative.append(slope / half)
    return ca.vertcat(*point), ca.vertcat(*derivative)


def rail_length(params: np.ndarray) -> float:
    """L (m) stored in a `local_parameters` vector."""
    return float(params[2])
