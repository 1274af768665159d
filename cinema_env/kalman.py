"""The constant-velocity Kalman filter of a subject (paper section 3.1, docs/math.md).

Frames and units: world ENU, metres, seconds. The step kernel (`cinema_env.step_kernel`) runs
the same filter for the whole team on arrays; this class is its reference.
"""

from __future__ import annotations

import numpy as np


class ConstantVelocityKalmanFilter:
    """Linear Kalman filter of a subject's state ξ = (p, v) ∈ R^6 (paper 3.1, docs/math.md).

    Model (world ENU, m, m/s): ``ṗ = v``, ``v̇ = w`` with w a white acceleration. Discretised
    over dt as the discrete white-noise-acceleration model, per axis

        F = [[1, dt], [0, 1]],   Q = σ_a² [[dt⁴/4, dt³/2], [dt³/2, dt²]],

    i.e. a piecewise-constant acceleration of standard deviation σ_a =
    `process_accel_std_m_s2` acting over each step. Measurements are positions with isotropic
    noise of standard deviation σ_m = `measurement_std_m`: ``z = p + n``, ``R = σ_m² I₃``.
    The state is set by the first `update` (position = measurement, velocity 0, covariance
    ``diag(σ_m², σ_v0²)`` with σ_v0 = `initial_velocity_std_m_s`) or by `reset`.

    Prior, process and measurement noise are the same on every axis, so the 6x6 covariance
    stays ``P2 ⊗ I3`` for a 2x2 per-axis covariance P2: the filter propagates P2 in plain floats
    (the three axes share one gain), which is exact and about twenty times cheaper.
    """

    def __init__(
        self,
        process_accel_std_m_s2: float = 1.0,
        measurement_std_m: float = 0.02,
        initial_velocity_std_m_s: float = 1.5,
    ) -> None:
        for name, value in (
            ("process_accel_std_m_s2", process_accel_std_m_s2),
            ("measurement_std_m", measurement_std_m),
            ("initial_velocity_std_m_s", initial_velocity_std_m_s),
        ):
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value}")
        self.process_accel_std_m_s2 = float(process_accel_std_m_s2)
        self.measurement_std_m = float(measurement_std_m)
        self.initial_velocity_std_m_s = float(initial_velocity_std_m_s)
        self._x: list[float] | None = None
        """(p, v) in plain floats (the arithmetic of 3-vectors is cheaper so, and the same)."""
        self._p2 = (0.0, 0.0, 0.0)
        """Per-axis covariance (var p, cov p-v, var v)."""

    @property
    def initialized(self) -> bool:
        """True once a state has been set by `reset` or a first `update`."""
        return self._x is not None

    @property
    def state(self) -> np.ndarray:
        """Estimated (p, v) (6,), world ENU, m and m/s (a copy)."""
        return np.array(self._require())

    @property
    def position(self) -> np.ndarray:
        """Estimated position (3,), world ENU, m."""
        return np.array(self._require()[:3])

    @property
    def velocity(self) -> np.ndarray:
        """Estimated velocity (3,), world ENU, m/s."""
        return np.array(self._require()[3:])

    @property
    def covariance(self) -> np.ndarray:
        """Covariance (6, 6) of the estimate, ordered as `state` (a copy)."""
        self._require()
        pp, pv, vv = self._p2
        return np.kron(np.array([[pp, pv], [pv, vv]]), np.eye(3))

    def _require(self) -> list[float]:
        if self._x is None:
            raise RuntimeError("the Kalman filter has no state yet: call reset() or update()")
        return self._x

    def reset(self, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Set the state to a position (3,) and velocity (3,) (default 0) with prior covariance."""
        v = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=float)
        self._x = np.concatenate([np.asarray(position, dtype=float), v]).tolist()
        self._p2 = (self.measurement_std_m**2, 0.0, self.initial_velocity_std_m_s**2)

    def predict(self, dt_s: float) -> None:
        """Propagate the estimate by `dt_s` seconds: x ← F x, P ← F P Fᵀ + Q."""
        px, py, pz, vx, vy, vz = self._require()
        self._x = [px + dt_s * vx, py + dt_s * vy, pz + dt_s * vz, vx, vy, vz]
        pp, pv, vv = self._p2
        q = self.process_accel_std_m_s2**2
        self._p2 = (
            pp + 2 * dt_s * pv + dt_s * dt_s * vv + q * dt_s**4 / 4,
            pv + dt_s * vv + q * dt_s**3 / 2,
            vv + q * dt_s**2,
        )

    def update(self, measured_position: np.ndarray) -> None:
        """Fuse a measured position (3,), world ENU, m (initialises the filter if needed)."""
        z = np.asarray(measured_position, dtype=float)
        if self._x is None:
            self.reset(z)
            return
        zx, zy, zz = z.tolist()
        px, py, pz, vx, vy, vz = self._x
        pp, pv, vv = self._p2
        r = self.measurement_std_m**2
        s = pp + r
        k_p, k_v = pp / s, pv / s
        ix, iy, iz = zx - px, zy - py, zz - pz
        self._x = [
            px + k_p * ix, py + k_p * iy, pz + k_p * iz,
            vx + k_v * ix, vy + k_v * iy, vz + k_v * iz,
        ]
        # Joseph form (I - K H) P (I - K H)^T + K R K^T, per axis.
        a = 1.0 - k_p
        self._p2 = (
            a * a * pp + k_p * k_p * r,
            a * (pv - k_v * pp) + k_p * k_v * r,
            vv - 2 * k_v * pv + k_v * k_v * pp + k_v * k_v * r,
        )

    def predict_positions(self, n_steps: int, dt_s: float) -> np.ndarray:
        """The planner's prediction ``p + k dt v`` for k = 0 .. n_steps - 1, shape (n_steps, 3)."""
        x = np.array(self._require())
        k = np.arange(n_steps, dtype=float)[:, None]
        return x[:3] + k * dt_s * x[3:]
