"""The optimised paths agree with straightforward references.

The compiled inner loop of all drones (`cinema_env.sim.inner_loop.InnerLoops`) against the
plain-Python loop it replaced, the batched observation builder against the field-by-field
single-drone one (both references are kept here only), and the step kernel (CasADi's compiled
filters, observation rows, walkers and action clipping; `rails_native.c`'s team rail step)
against per-object references: one `ConstantVelocityKalmanFilter` per subject,
`VirtualRail.closest_theta` and `frame`, `observation_rows` on Python floats,
`WaypointWalker`'s own positions, `np.clip` and `action_to_input`.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from cinema_env.actors import RandomWalker, WaypointWalker
from cinema_env.camera import BEBOP2_INTRINSICS
from cinema_env.costs import targets_array
from cinema_env.kalman import ConstantVelocityKalmanFilter
from cinema_env.model import DEFAULT_PARAMS, GRAVITY_M_S2, QuadrotorParams, action_to_input
from cinema_env.observation import (
    LOOKAHEAD_M,
    RAIL_WINDOW_AHEAD_M,
    RAIL_WINDOW_BEHIND_M,
    THETA_SEARCH_WINDOW_M,
    DroneView,
    ObservationLayout,
    build_observations,
    framing_row,
    observation_rows,
)
from cinema_env.rails import VirtualRail
from cinema_env.rails_native import rail_library
from cinema_env.scene import FramingTarget
from cinema_env.sim.inner_loop import (
    COMMAND_SIZE,
    MIN_TILT_COMPENSATION,
    WRENCH_SIZE,
    InnerLoops,
)
from cinema_env.step_kernel import KernelSetup, StepKernel
from cinema_env.team_inputs import ActionWriter, ActorReader
from tests import reference as numpy_reference

ATTITUDE_NATURAL_FREQUENCY_RAD_S = 25.0
ATTITUDE_DAMPING = 0.9
YAW_RATE_GAIN_PER_S = 15.0
VERTICAL_SPEED_GAIN_PER_S = 5.0

Wrench = tuple[tuple[float, float, float], tuple[float, float, float]]


class ReferenceInnerLoop:
    """The inner loop of one drone in plain Python floats, as the sim ran it before it was
    compiled (the reference that `InnerLoops` must reproduce).

    `set_command` latches the physical input (vz m/s, roll rad, pitch rad, yaw rate rad/s);
    `wrench` is called once per physics step with the body's pose and velocity and returns the
    force (N) and torque (N m) to apply to the body's centre of mass, both in world ENU.
    Gyroscopic coupling (omega x I omega, below 1e-4 N m at the model's rates) is left to the
    PD to reject.
    """

    __slots__ = (
        "_k", "_mass", "_ref_decay",
        "_cmd_vz", "_cmd_roll", "_cmd_pitch", "_cmd_yaw_rate",
        "_ref_roll", "_ref_pitch", "_f0", "_f1", "_f2", "_f3",
    )

    def __init__(self, params: QuadrotorParams, dt_s: float) -> None:
        """Gains from the params' inertia and rates; `dt_s` is the physics step (s)."""
        ixx, iyy, izz = params.inertia_kg_m2
        d = params.arm_length_m / math.sqrt(2.0)
        c = params.yaw_torque_per_thrust_m
        wn = ATTITUDE_NATURAL_FREQUENCY_RAD_S
        kp = wn * wn
        kd = 2.0 * ATTITUDE_DAMPING * wn
        tau_a = params.attitude_rate_per_s
        self._mass = params.mass_kg
        self._ref_decay = math.exp(-tau_a * dt_s)
        # Constants of `wrench`, in the order it unpacks them.
        self._k = (
            tau_a,
            kp,
            kd - tau_a,  # reference-rate coefficient: kd ref' plus the feed-forward -tau_a ref'
            kd,
            YAW_RATE_GAIN_PER_S,
            ixx / (4.0 * d),  # rotor thrust per rad/s^2 of roll acceleration
            iyy / (4.0 * d),
            izz / (4.0 * c),
            params.mass_kg / 4.0,
            VERTICAL_SPEED_GAIN_PER_S,
            params.max_thrust_to_weight * params.mass_kg * GRAVITY_M_S2 / 4.0,
            1.0 - math.exp(-dt_s / params.rotor_time_constant_s),
            d,
            c,
            params.mass_kg * params.drag_per_s,
        )
        self.reset(0.0, 0.0)

    def reset(self, roll: float, pitch: float) -> None:
        """Start from the given attitude (rad): reference there, zero command, rotors at the
        thrust that holds the weight."""
        self._cmd_vz = self._cmd_roll = self._cmd_pitch = self._cmd_yaw_rate = 0.0
        self._ref_roll, self._ref_pitch = roll, pitch
        tilt = max(math.cos(roll) * math.cos(pitch), MIN_TILT_COMPENSATION)
        hover = self._mass * GRAVITY_M_S2 / (4.0 * tilt)
        self._f0 = self._f1 = self._f2 = self._f3 = hover

    def set_command(self, vz: float, roll: float, pitch: float, yaw_rate: float) -> None:
        """Latch a (clipped) piloting command: vz (m/s, world up), roll, pitch (rad), yaw rate
        (rad/s)."""
        self._cmd_vz = vz
        self._cmd_roll = roll
        self._cmd_pitch = pitch
        self._cmd_yaw_rate = yaw_rate

    def wrench(
        self,
        orientation: tuple[float, float, float, float],
        linear_velocity: tuple[float, float, float],
        angular_velocity: tuple[float, float, float],
    ) -> Wrench:
        """Advance the loop one physics step; the (force, torque) on the body in world ENU.

        `orientation` is PyBullet's quaternion (x, y, z, w); velocities are world-frame (m/s,
        rad/s) as `getBaseVelocity` returns them.
        """
        tau_a, kp, k_ref_rate, kd, k_yaw, g_roll, g_pitch, g_yaw, quarter_mass, k_vz, f_max, \
            alpha, d, c, drag = self._k
        qx, qy, qz, qw = orientation
        # Rotation matrix world_from_body.
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx_, wy_, wz_ = qw * qx, qw * qy, qw * qz
        r00 = 1.0 - 2.0 * (yy + zz)
        r01 = 2.0 * (xy - wz_)
        r02 = 2.0 * (xz + wy_)
        r10 = 2.0 * (xy + wz_)
        r11 = 1.0 - 2.0 * (xx + zz)
        r12 = 2.0 * (yz - wx_)
        r20 = 2.0 * (xz - wy_)
        r21 = 2.0 * (yz + wx_)
        r22 = 1.0 - 2.0 * (xx + yy)
        cos_pitch = math.sqrt(r21 * r21 + r22 * r22)
        roll = math.atan2(r21, r22)
        pitch = math.atan2(-r20, cos_pitch)
        sin_roll = r21 / cos_pitch
        cos_roll = r22 / cos_pitch
        # Body rates (p, q, r) = R^T omega_world, then Euler rates.
        wx, wy, wz = angular_velocity
        p = r00 * wx + r10 * wy + r20 * wz
        q = r01 * wx + r11 * wy + r21 * wz
        r = r02 * wx + r12 * wy + r22 * wz
        s = q * sin_roll + r * cos_roll
        roll_rate = p - s * r20 / cos_pitch
        pitch_rate = q * cos_roll - r * sin_roll
        yaw_rate = s / cos_pitch

        # Reference model (exact discretisation of ref' = tau_a (cmd - ref)), PD + feed-forward.
        decay = self._ref_decay
        cmd = self._cmd_roll
        ref = cmd + (self._ref_roll - cmd) * decay
        self._ref_roll = ref
        roll_acc = k_ref_rate * tau_a * (cmd - ref) + kp * (ref - roll) - kd * roll_rate
        cmd = self._cmd_pitch
        ref = cmd + (self._ref_pitch - cmd) * decay
        self._ref_pitch = ref
        pitch_acc = k_ref_rate * tau_a * (cmd - ref) + kp * (ref - pitch) - kd * pitch_rate
        yaw_acc = k_yaw * (self._cmd_yaw_rate - yaw_rate)
        # Body angular acceleration W(roll, pitch) (Euler accelerations), as rotor thrusts.
        ax = g_roll * (roll_acc + r20 * yaw_acc)
        ay = g_pitch * (cos_roll * pitch_acc + sin_roll * cos_pitch * yaw_acc)
        az = g_yaw * (cos_roll * cos_pitch * yaw_acc - sin_roll * pitch_acc)

        # Collective from the vertical-speed loop, compensated for tilt.
        vx, vy, vz = linear_velocity
        tilt = r22 if r22 > MIN_TILT_COMPENSATION else MIN_TILT_COMPENSATION
        quarter = quarter_mass * (GRAVITY_M_S2 + k_vz * (self._cmd_vz - vz)) / tilt

        # X mixer: rotors FL (+d,+d, spin +), FR (+d,-d, -), RR (-d,-d, +), RL (-d,+d, -);
        # yaw cut to what fits after collective, roll and pitch; saturation; rotor lag.
        b0, b1 = quarter + ax - ay, quarter - ax - ay
        b2, b3 = quarter - ax + ay, quarter + ax + ay
        yaw_max = min(f_max - b0, f_max - b2, b1, b3)
        yaw_min = max(-b0, -b2, b1 - f_max, b3 - f_max)
        az = max(min(az, max(yaw_max, 0.0)), min(yaw_min, 0.0))
        f = quarter + ax - ay + az
        f = 0.0 if f < 0.0 else (f_max if f > f_max else f)
        f0 = self._f0 + alpha * (f - self._f0)
        f = quarter - ax - ay - az
        f = 0.0 if f < 0.0 else (f_max if f > f_max else f)
        f1 = self._f1 + alpha * (f - self._f1)
        f = quarter - ax + ay + az
        f = 0.0 if f < 0.0 else (f_max if f > f_max else f)
        f2 = self._f2 + alpha * (f - self._f2)
        f = quarter + ax + ay - az
        f = 0.0 if f < 0.0 else (f_max if f > f_max else f)
        f3 = self._f3 + alpha * (f - self._f3)
        self._f0, self._f1, self._f2, self._f3 = f0, f1, f2, f3

        # Wrench of the lagged rotor thrusts, rotated to the world; drag is horizontal, world.
        total = f0 + f1 + f2 + f3
        bx = d * (f0 - f1 - f2 + f3)
        by = d * (f2 + f3 - f0 - f1)
        bz = c * (f0 - f1 + f2 - f3)
        return (
            (total * r02 - drag * vx, total * r12 - drag * vy, total * r22),
            (
                r00 * bx + r01 * by + r02 * bz,
                r10 * bx + r11 * by + r12 * bz,
                r20 * bx + r21 * by + r22 * bz,
            ),
        )


def test_compiled_inner_loops_match_the_python_reference_over_a_run() -> None:
    """Three drones, random attitudes, velocities and commands (including saturating ones),
    200 physics steps with the loops' internal states carried along."""
    rng = np.random.default_rng(3)
    dt = 1.0 / 240.0
    n = 3
    compiled = InnerLoops(DEFAULT_PARAMS, dt, n)
    references = [ReferenceInnerLoop(DEFAULT_PARAMS, dt) for _ in range(n)]
    for j, reference in enumerate(references):
        roll, pitch = rng.uniform(-0.3, 0.3, 2)
        compiled.reset(j, roll, pitch)
        reference.reset(roll, pitch)
    for step in range(200):
        if step % 20 == 0:
            commands = rng.uniform(-1.0, 1.0, (n, COMMAND_SIZE)) * [2.0, 0.6, 0.6, 2.0]
            compiled.commands[:] = commands.ravel()
            for reference, row in zip(references, commands.tolist(), strict=True):
                reference.set_command(*row)
        rows = []
        for _ in range(n):
            orientation = pb.getQuaternionFromEuler(rng.uniform(-0.5, 0.5, 3).tolist())
            rows.append([*orientation, *rng.normal(0.0, 2.0, 6)])
        compiled.measurements[:] = np.ravel(rows)
        compiled.advance()
        expected = [
            reference.wrench(tuple(r[0:4]), tuple(r[4:7]), tuple(r[7:10]))
            for reference, r in zip(references, rows, strict=True)
        ]
        np.testing.assert_allclose(
            compiled.wrenches.reshape(n, WRENCH_SIZE), np.reshape(expected, (n, WRENCH_SIZE)),
            rtol=0.0, atol=1e-9,
        )
        np.testing.assert_allclose(
            compiled.rotor_thrusts_n,
            [(r._f0, r._f1, r._f2, r._f3) for r in references], rtol=0.0, atol=1e-9,
        )


def reference_observation(
    layout: ObservationLayout, drone: DroneView, subject_estimates: np.ndarray,
    other_positions: np.ndarray, time_remaining_s: float,
) -> np.ndarray:
    """One drone's observation, field by field with the rail's array evaluations."""
    obs = np.empty(layout.size, dtype=np.float32)
    s = layout.slices
    p = drone.position
    theta, rail = drone.rail_progress, drone.rail
    closest = rail.point(theta)
    obs[s["position"]] = p
    obs[s["velocity"]] = drone.velocity
    obs[s["attitude"]] = drone.attitude
    obs[s["gimbal"]] = drone.gimbal
    rel_subjects = subject_estimates.copy()
    rel_subjects[:, 0:3] -= p
    obs[s["subjects"]] = rel_subjects.ravel()
    obs[s["rail_progress"]] = theta
    obs[s["rail_length"]] = rail.length
    obs[s["rail_closest"]] = closest - p
    obs[s["rail_tangent"]] = rail.tangent(theta)
    obs[s["rail_lookahead"]] = (rail.point(theta + np.asarray(LOOKAHEAD_M)) - p).ravel()
    obs[s["beta"]] = drone.beta
    obs[s["time_remaining_s"]] = time_remaining_s
    obs[s["rail_contour_error"]] = np.linalg.norm(closest - p)
    obs[s["rail_params"]] = rail.solver_parameters(
        theta, RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M
    )
    obs[s["framing"]] = drone.targets.T.ravel()
    obs[s["others"]] = (other_positions - p).ravel()
    i = BEBOP2_INTRINSICS
    own = np.concatenate([p, drone.velocity, drone.attitude, drone.gimbal])
    features = numpy_reference.learner_features(
        own, subject_estimates[:, 0:3], drone.targets.T, closest, rail.tangent(theta),
        other_positions, i.fx, i.fy, i.cx, i.cy, i.width_px, i.height_px,
    )
    start = s["subject_image"].start
    obs[start : start + features.size] = features
    return obs


def test_batched_observations_match_the_field_by_field_reference() -> None:
    """Three drones on different rails (one theta* past the rail's end), two subjects."""
    rng = np.random.default_rng(5)
    layout = ObservationLayout(n_subjects=2, n_drones=3)
    rails = [
        VirtualRail(np.array([[0.0, 0.0, 2.0], [5.0, 1.0, 2.5], [9.0, -2.0, 3.0]])),
        VirtualRail(np.array([[0.0, -3.0, 2.0], [12.0, -3.0, 2.0]])),
        VirtualRail(np.array([[1.0, 1.0, 1.0], [2.0, 3.0, 1.5], [0.0, 5.0, 2.0]])),
    ]
    framing = (FramingTarget(0, (300.0, 200.0), 4.0), FramingTarget(1, (500.0, 260.0), 6.0))
    views = [
        DroneView(
            rng.normal(0.0, 3.0, 3), rng.normal(0.0, 1.0, 3), rng.normal(0.0, 0.2, 3),
            rng.normal(0.0, 0.2, 2), rail, theta, beta, targets_array(framing, 2),
        )
        for rail, theta, beta in zip(rails, (0.3, 7.5, rails[2].length - 0.5), (0.0, 1.0, 2.0),
                                     strict=True)
    ]
    estimates = rng.normal(0.0, 2.0, (2, 6))
    positions = np.array([v.position for v in views])
    others = np.array([np.delete(positions, i, axis=0) for i in range(3)])
    batch = build_observations(layout, views, estimates, others, 12.5)
    for view, row, other in zip(views, batch, others, strict=True):
        expected = reference_observation(layout, view, estimates, other, 12.5)
        np.testing.assert_allclose(row, expected, rtol=1e-6, atol=1e-6)


class ReferenceKernel:
    """The step kernel's numbers from per-object code: a `ConstantVelocityKalmanFilter` per
    subject, `VirtualRail.closest_theta` near the previous theta* and `frame`, the volume test
    and `observation_rows` on Python floats."""

    def __init__(self, setup: KernelSetup) -> None:
        self.setup = setup
        self.filters: list[ConstantVelocityKalmanFilter] = []
        self.thetas = np.zeros(setup.layout.n_drones)

    def measured(self, measurements: np.ndarray, subject_draws: np.ndarray) -> np.ndarray:
        std = self.setup.subject_noise_std_m
        return measurements + (0.0 + std * subject_draws) if std > 0 else measurements

    def reset_filters(self, measured: np.ndarray) -> None:
        self.filters = [self.setup.filter() for _ in measured]
        for kf, z in zip(self.filters, measured, strict=True):
            kf.update(z)

    def advance(self, rails: list[VirtualRail], states: np.ndarray, measured: np.ndarray,
                fresh: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for kf, z, is_fresh in zip(self.filters, measured, fresh, strict=True):
            kf.predict(dt)
            if is_fresh:
                kf.update(z)
        previous = self.thetas.copy()
        self.thetas = np.array([
            rail.closest_theta(p, near=near, window_m=THETA_SEARCH_WINDOW_M)
            for rail, p, near in zip(rails, states[:, :3], previous.tolist(), strict=True)
        ])
        dots = (self.thetas - previous) / dt if dt > 0 else np.zeros_like(previous)
        low, high = np.array(self.setup.volume_min), np.array(self.setup.volume_max)
        left = np.array([float(not (all(low <= p) and all(p <= high))) for p in states[:, :3]])
        return self.thetas.copy(), dots, left

    def rows(self, rails: list[VirtualRail], states: np.ndarray, velocities: np.ndarray,
             own_draws: np.ndarray, betas: list[float], framing_rows: list[list[float]],
             time_remaining_s: float) -> tuple[np.ndarray, np.ndarray]:
        own = np.concatenate([states[:, 0:3], velocities, states[:, 5:10]], axis=1)
        for column, (f, std) in enumerate(self.setup.noisy_fields):
            own[:, 3 * f : 3 * f + 3] += std * own_draws[:, column]
        m = len(rails)
        others = np.array([np.delete(states[:, 0:3], i, axis=0) for i in range(m)])
        estimates = np.array([kf.state for kf in self.filters]).reshape(-1, 6)
        frames = np.array([rail.frame(t, LOOKAHEAD_M)
                           for rail, t in zip(rails, self.thetas.tolist(), strict=True)])
        return observation_rows(
            self.setup.layout, own, rails, self.thetas.tolist(), betas, framing_rows,
            estimates, others.reshape(m, m - 1, 3), time_remaining_s, [1.0] * m,
            self.setup.intrinsics,
        ), frames


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("subject_noise_std_m", [0.0, 0.03])
def test_step_kernel_equals_the_per_object_reference_bit_for_bit(
    subject_noise_std_m: float, native: bool
) -> None:
    """The step kernel (compiled, and on CasADi's virtual machine with the rail step's Python
    reference) against `ReferenceKernel` (Kalman filters, with and without simulated
    measurement noise, theta*, its rate, the volume test, observation rows with own-state
    noise, rail frames): three drones on three rails (theta* before and past the ends,
    solver windows refitted as theta* moves, a rail change), two subjects with missing
    measurements, steps of varying length (zero included), drones outside the volume; 300
    steps, every byte equal. Every tenth step a drone sits at (0, -0, 2): there the rows are
    equal as numbers (the compiled code subtracts a zero position as it is, the reference as
    +0, which can differ in the sign of a zero)."""
    layout = ObservationLayout(n_subjects=2, n_drones=3)
    setup = KernelSetup(
        layout, (-5.0, -6.0, 0.0), (12.0, 8.0, 6.0), ((0, 0.05), (2, 0.01)), 0.02, 1.0 / 30.0,
        subject_noise_std_m,
    )
    if native and rail_library() is None:
        pytest.skip("no C compiler: the kernel runs its Python reference")
    kernel, reference = StepKernel(setup, native=native), ReferenceKernel(setup)
    rng = np.random.default_rng(11)
    rails = [
        VirtualRail(np.array([[0.0, 0.0, 2.0], [5.0, 1.0, 2.5], [9.0, -2.0, 3.0]])),
        VirtualRail(np.array([[0.0, -3.0, 2.0], [12.0, -3.0, 2.0]])),
        VirtualRail(np.array([[1.0, 1.0, 1.0], [2.0, 3.0, 1.5], [0.0, 5.0, 2.0]])),
    ]
    framing = (FramingTarget(0, (300.0, 200.0), 4.0), FramingTarget(1, (500.0, 260.0), 6.0))
    framing_rows = [framing_row(targets_array(framing, 2))] * 3
    betas = [0.0, 1.0, 2.0]
    subjects = rng.normal(0.0, 2.0, (2, 3))
    assert kernel.draws.size == (6 if subject_noise_std_m else 0) + 18
    kernel.set_shots(rails, betas, framing_rows)
    kernel.measurements[:] = subjects
    kernel.draws[:] = rng.standard_normal(kernel.draws.size)
    kernel.reset_filters()
    reference.reset_filters(reference.measured(subjects, kernel.subject_draws))
    kernel.thetas[:] = reference.thetas[:] = [0.0, 3.0, rails[2].length]
    theta = np.array([0.0, 3.0, rails[2].length])
    outside = []
    for step in range(300):
        if step == 150:  # a live rail change: new tables, refitted windows
            rails[1] = VirtualRail(np.array([[0.0, -4.0, 2.5], [6.0, -1.0, 2.0]]))
            kernel.set_shots(rails, betas, framing_rows)
        theta = theta + rng.normal(0.1, 0.3, 3)
        positions = np.array([rail.point(t) for rail, t in zip(rails, theta, strict=True)])
        positions += rng.normal(0.0, 0.5 if step % 2 else 3.0, positions.shape)
        if step % 10 == 0:
            positions[0] = (0.0, -0.0, 2.0)
        states = np.concatenate([positions, rng.normal(0.0, 1.0, (3, 7))], axis=1)
        subjects += rng.normal(0.0, 0.05, subjects.shape)
        velocities = rng.normal(0.0, 1.0, (3, 3))
        draws = rng.standard_normal(kernel.draws.size)
        fresh = (rng.uniform(size=2) > 0.3).astype(float)
        dt = (None, 0.05, 0.0, None)[step % 4]
        kernel.states[:], kernel.velocities[:] = states, velocities
        kernel.measurements[:] = subjects
        kernel.fresh[:], kernel.draws[:] = fresh, draws
        kernel.advance(dt)
        expected = reference.advance(
            rails, states, reference.measured(subjects, kernel.subject_draws), fresh,
            setup.control_dt_s if dt is None else dt,
        )
        for name, value in zip(("thetas", "theta_dots", "left_volume"), expected, strict=True):
            assert kernel.array(name).tobytes() == value.tobytes(), name
        outside += kernel.left_volume.tolist()
        rows = kernel.rows(4.5 - step / 30.0)
        expected_rows, frames = reference.rows(
            rails, states, velocities, kernel.own_draws, betas, framing_rows, 4.5 - step / 30.0
        )
        assert rows.dtype == np.float32
        if step % 10 == 0:
            assert np.array_equal(rows, expected_rows)
        else:
            assert rows.tobytes() == expected_rows.tobytes()
        assert kernel.points.tobytes() == np.ascontiguousarray(frames[:, 0:3]).tobytes()
        assert kernel.tangents.tobytes() == np.ascontiguousarray(frames[:, 3:6]).tobytes()
        assert kernel.lookahead.tobytes() == np.ascontiguousarray(frames[:, 6:]).tobytes()
    assert 0.0 < np.mean(outside) < 1.0


@pytest.mark.parametrize("native", [True, False])
def test_actor_reader_equals_the_walkers_own_positions(native: bool) -> None:
    """Scripted walkers evaluated in one compiled call (a looping walk with pauses, a late
    start, a single leg that ends) and a random walker in Python: every position and velocity
    equal to the motions' own, byte for byte, over 40 s of 1/30 s steps (several laps)."""
    motions = [
        WaypointWalker([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]], [1.5, 1.0, 2.0], [0.5, 0.0, 1.0],
                       loop=True),
        WaypointWalker([[1.0, 1.0, 0.9], [6.0, 2.0, 0.9]], 1.2, start_time_s=2.5),
        RandomWalker((-5.0, -5.0), (5.0, 5.0), 1.0, seed=3),
        WaypointWalker([[0.0, 0.0], [2.0, 0.0]], 0.8, 0.0),
    ]
    positions, velocities = np.zeros((4, 3)), np.zeros((4, 3))
    reader = ActorReader(motions, positions, velocities, native=native)
    assert len(reader._walkers) == 3
    for _ in range(1200):
        for motion in motions:
            motion.step(1.0 / 30.0)
        reader.read()
        assert positions.tobytes() == np.array([m.position for m in motions]).tobytes()
        assert velocities.tobytes() == np.array([m.velocity for m in motions]).tobytes()


@pytest.mark.parametrize("native", [True, False])
def test_action_writer_equals_numpy_clip_and_scale(native: bool) -> None:
    """Actions inside, on and beyond the box (signed zeros, +-1, huge values) give the clipped
    actions and physical inputs of `np.clip` and `action_to_input`, byte for byte, compiled
    and on CasADi's virtual machine; any non-finite entry writes nothing and reports it."""
    rng = np.random.default_rng(5)
    raw, clipped, inputs = np.zeros((4, 6)), np.zeros((4, 6)), np.zeros((4, 6))
    writer = ActionWriter(raw, clipped, inputs, DEFAULT_PARAMS, native=native)
    specials = np.array([0.0, -0.0, 1.0, -1.0, 1.0 + 1e-16, -1e300, 1e300, 0.999999])
    for trial in range(200):
        values = rng.normal(0.0, 0.3 if trial % 2 else 3.0, (4, 6))
        mask = rng.random((4, 6)) < 0.3
        values[mask] = rng.choice(specials, mask.sum())
        expected = np.clip(values, -1.0, 1.0)
        raw[:] = values
        assert writer.write()
        assert clipped.tobytes() == expected.tobytes()
        assert inputs.tobytes() == action_to_input(expected).tobytes()
    for bad in (np.nan, np.inf, -np.inf):
        raw[:] = 0.0
        raw[2, 3] = bad
        clipped[:] = inputs[:] = 7.0
        assert not writer.write()
        assert (clipped == 7.0).all() and (inputs == 7.0).all()


def test_step_draws_the_noise_numpy_draws() -> None:
    """`step` with a noise source: the draws Generator.standard_normal gives, in order, over
    120 steps and a change of generator, and the generator left where numpy leaves it."""
    layout = ObservationLayout(n_subjects=2, n_drones=2)
    setup = KernelSetup(
        layout, (-5.0, -6.0, 0.0), (12.0, 8.0, 6.0), ((1, 0.1),), 0.02, 1.0 / 30.0, 0.04
    )
    kernel = StepKernel(setup)
    rails = [VirtualRail(np.array([[0.0, 0.0, 2.0], [9.0, 1.0, 2.0]]))] * 2
    framing = (FramingTarget(0, (300.0, 200.0), 4.0), FramingTarget(1, (500.0, 260.0), 6.0))
    kernel.set_shots(rails, [1.0, 1.0], [framing_row(targets_array(framing, 2))] * 2)
    kernel.set_noise_source(np.random.default_rng(7))
    kernel.measurements[:] = [[1.0, 2.0, 0.9], [3.0, -1.0, 0.9]]
    kernel.draw_noise()
    kernel.reset_filters()
    references = {0: np.random.default_rng(7), 60: np.random.default_rng(8)}
    reference = references[0]
    reference.standard_normal(kernel.draws.size)
    for step in range(120):
        if step == 60:
            kernel.set_noise_source(np.random.default_rng(8))
            reference = references[60]
        kernel.step(4.0 - step / 30.0)
        assert kernel.draws.tobytes() == reference.standard_normal(kernel.draws.size).tobytes()
    assert kernel.noise_source is not None
    assert kernel.noise_source.bit_generator.state == reference.bit_generator.state
