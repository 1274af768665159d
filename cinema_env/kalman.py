"""The constant-velocity Kalman filter of a subject (paper section 3.1, docs/math.md).

Frames and units: world ENU, metres, seconds. The filter's arithmetic is written once, in
`kalman_predict` and `kalman_update`, over plain arithmetic, so it runs on Python floats (the
`ConstantVelocityKalmanFilter` object) and on CasADi symbols: `team_filters` is every subject's
step of the team (with the simulated measurement noise applied), compiled by the step kernel
(`cinema_env.step_kernel`) and called on its named arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from cinema_env.symbolic import dual

FILTER_OUTPUTS = ("next_filter_states", "next_filter_covariances")
"""The names of `team_filters`' outputs."""


def kalman_predict(x: Sequence[Any], p2: Sequence[Any], dt: Any, dt2: Any, dt3: Any,
                   dt4: Any, q: Any) -> tuple[list[Any], tuple[Any, Any, Any]]:
    """x <- F x, P <- F P F^T + Q over dt (s) for the state (p, v) (6) and the per-axis
    covariance (var p, cov p-v, var v); dt2, dt3, dt4 are dt's powers, q = sigma_a^2."""
    px, py, pz, vx, vy, vz = x
    pp, pv, vv = p2
    return [px + dt * vx, py + dt * vy, pz + dt * vz, vx, vy, vz], (
        pp + 2 * dt * pv + dt * dt * vv + q * dt4 / 4,
        pv + dt * vv + q * dt3 / 2,
        vv + q * dt2,
    )


def kalman_update(x: Sequence[Any], p2: Sequence[Any], z: Sequence[Any], r: Any
                  ) -> tuple[list[Any], tuple[Any, Any, Any]]:
    """Fuse a measured position z (3) with noise variance r = sigma_m^2 (m^2): the new state
    and the Joseph-form covariance (I - K H) P (I - K H)^T + K R K^T, per axis."""
    px, py, pz, vx, vy, vz = x
    pp, pv, vv = p2
    zx, zy, zz = z
    s = pp + r
    k_p, k_v = pp / s, pv / s
    ix, iy, iz = zx - px, zy - py, zz - pz
    a = 1.0 - k_p
    return [
        px + k_p * ix, py + k_p * iy, pz + k_p * iz, vx + k_v * ix, vy + k_v * iy, vz + k_v * iz,
    ], (
        a * a * pp + k_p * k_p * r,
        a * (pv - k_v * pp) + k_p * k_v * r,
        vv - 2 * k_v * pv + k_v * k_v * pp + k_v * k_v * r,
    )


@dual(outputs=FILTER_OUTPUTS)
def team_filters(filter_states: ca.SX, filter_covariances: ca.SX, measurements: ca.SX,
                 subject_draws: ca.SX, fresh: ca.SX, dt_powers: ca.SX, filter_constants: ca.SX,
                 simulated_noise: bool) -> tuple[ca.SX, ca.SX]:
    """Every subject's filter step: predict over dt_powers[0] seconds, then, where fresh[k] is 1,
    update on its measurement.

    filter_states (6, K) (p, v) per subject; filter_covariances (3, K) per-axis covariances;
    measurements (3, K) measured positions (m, world), to which, with `simulated_noise`, the
    simulated noise filter_constants[2] * subject_draws (3, K) is added; fresh (K,) 0/1;
    dt_powers (4,) dt and its powers dt^2, dt^3, dt^4; filter_constants (3,) q = sigma_a^2,
    r = sigma_m^2 and the simulated noise's std (m). Returns the new states and covariances.
    """
    q, r, std = filter_constants[0], filter_constants[1], filter_constants[2]
    states, covariances = [], []
    for k in range(filter_states.shape[1]):
        z = [measurements[c, k] for c in range(3)]
        if simulated_noise:
            z = [z[c] + (0.0 + std * subject_draws[c, k]) for c in range(3)]
        x, p2 = kalman_predict(
            [filter_states[c, k] for c in range(6)], [filter_covariances[c, k] for c in range(3)],
            dt_powers[0], dt_powers[1], dt_powers[2], dt_powers[3], q,
        )
        updated_x, updated_p2 = kalman_update(x, p2, z, r)
        states.append(ca.vertcat(*(ca.if_else(fresh[k], u, v) for u, v in zip(
            updated_x, x, strict=True))))
        covariances.append(ca.vertcat(*(ca.if_else(fresh[k], u, v) for u, v in zip(
            updated_p2, p2, strict=True))))
    n = filter_states.shape[1]
    return ca.horzcat(*states) if n else ca.SX(6, 0), ca.horzcat(*covariances) if n else ca.SX(3, 0)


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
    (the three axes share one gain), which is exact. The arithmetic is `kalman_predict` and
    `kalman_update`.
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
        self._x, self._p2 = kalman_predict(
            self._require(), self._p2, dt_s, dt_s**2, dt_s**3, dt_s**4,
            self.process_accel_std_m_s2**2,
        )

    def update(self, measured_position: np.ndarray) -> None:
        """Fuse a measured position (3,), world ENU, m (initialises the filter if needed)."""
        z = np.asarray(measured_position, dtype=float)
        if self._x is None:
            self.reset(z)
            return
        self._x, self._p2 = kalman_update(
            self._x, self._p2, z.tolist(), self.measurement_std_m**2
        )

    def predict_positions(self, n_steps: int, dt_s: float) -> np.ndarray:
        """The planner's prediction ``p + k dt v`` for k = 0 .. n_steps - 1, shape (n_steps, 3)."""
        x = np.array(self._require())
        k = np.arange(n_steps, dtype=float)[:, None]
        return x[:3] + k * dt_s * x[3:]
