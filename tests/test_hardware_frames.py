"""Frame conversions, thrust maps, input limits and the mocap store of `cinema_env.hardware`.

Expected values come from rotation matrices built in the test (and scipy's Rotation), not from
the functions under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cinema_env.hardware import frames
from cinema_env.hardware.autopilot import ThrustMap
from cinema_env.hardware.safety import clamp_input
from cinema_env.hardware.subjects import MocapSubjects
from cinema_env.model import DEFAULT_PARAMS

T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
S_FRD_FLU = np.diag([1.0, -1.0, -1.0])
ANGLES = [(0.1, 0.2, 0.3), (-0.3, 0.25, 2.9), (0.0, -0.35, -1.2), (0.2, 0.0, math.pi / 2)]


def _zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def test_world_vectors_swap_east_north_and_flip_up() -> None:
    east_north_up = np.array([1.0, 2.0, 3.0])
    assert frames.enu_ned(east_north_up) == pytest.approx([2.0, 1.0, -3.0])
    assert frames.enu_ned(frames.enu_ned(east_north_up)) == pytest.approx(east_north_up)
    assert frames.flu_frd([1.0, 2.0, 3.0]) == pytest.approx([1.0, -2.0, -3.0])


@pytest.mark.parametrize("angles", ANGLES)
def test_euler_conversion_is_the_same_physical_rotation(angles: tuple[float, float, float]) -> None:
    r_enu_flu = _zyx(*angles)
    r_ned_frd = T_ENU_NED @ r_enu_flu @ S_FRD_FLU
    assert _zyx(*frames.euler_enu_ned(*angles)) == pytest.approx(r_ned_frd, abs=1e-12)
    assert frames.euler_enu_ned(*frames.euler_enu_ned(*angles)) == pytest.approx(angles)


@pytest.mark.parametrize("angles", ANGLES)
def test_quaternion_matches_scipy_and_round_trips(angles: tuple[float, float, float]) -> None:
    q = frames.quaternion_from_euler(*angles)
    expected = Rotation.from_matrix(_zyx(*angles)).as_quat()  # (x, y, z, w)
    sign = np.sign(q[0] * expected[3])
    assert q == pytest.approx(sign * np.r_[expected[3], expected[:3]], abs=1e-12)
    assert frames.attitude_from_quaternion_ned(frames.attitude_quaternion_ned(*angles)) == (
        pytest.approx(angles)
    )


def test_positive_model_pitch_is_nose_down_in_ned() -> None:
    q = frames.attitude_quaternion_ned(0.0, 0.2, math.pi / 2)  # facing north, nose down
    forward_ned = Rotation.from_quat(np.r_[q[1:], q[0]]).apply([1.0, 0.0, 0.0])
    assert forward_ned[0] > 0.9 and forward_ned[2] == pytest.approx(math.sin(0.2))


def test_gimbal_down_and_left_become_mavlink_negative_pitch_and_yaw() -> None:
    assert frames.gimbal_mavlink(0.3, 0.1) == (-0.3, -0.1)


def test_px4_thrust_holds_hover_and_its_loop_is_a_first_order_lag() -> None:
    tm = ThrustMap(hover_thrust=0.4, gain_per_m_s=0.2)
    assert tm.px4_thrust(0.0, 0.0, 0.0, 0.0) == pytest.approx(0.4)
    assert tm.vertical_acceleration(0.4, 0.0, 0.0) == pytest.approx(0.0)
    # Tilted: the thrust grows by 1 / (cos roll cos pitch) and the vehicle still holds height.
    thrust = tm.px4_thrust(0.0, 0.0, 0.2, 0.1)
    assert tm.vertical_acceleration(thrust, 0.2, 0.1) == pytest.approx(0.0, abs=1e-12)
    # Closed loop: dvz/dt = g gain / hover (vz_cmd - vz).
    accel = tm.vertical_acceleration(tm.px4_thrust(1.0, 0.5, 0.0, 0.0), 0.0, 0.0)
    assert accel == pytest.approx(9.81 * 0.2 / 0.4 * 0.5)


def test_ardupilot_climb_rate_encoding_inverts() -> None:
    tm = ThrustMap()
    assert tm.ardupilot_thrust(0.0) == 0.5
    for vz in (-1.2, -0.3, 0.4, 2.0):
        assert tm.ardupilot_climb_rate(tm.ardupilot_thrust(vz)) == pytest.approx(vz)
    assert tm.ardupilot_thrust(2.5) == 1.0 and tm.ardupilot_thrust(-1.5) == 0.0


def test_inputs_are_clamped_to_the_model_box_and_the_gimbal_range() -> None:
    scale = DEFAULT_PARAMS.input_scale
    u = clamp_input(3 * scale * np.array([1, -1, 1, -1, 1, 1]), gimbal=np.zeros(2))
    assert u == pytest.approx(scale * np.array([1, -1, 1, -1, 1, 1]))
    at_top = np.array([DEFAULT_PARAMS.gimbal_pitch_range_rad[1], 0.0])
    assert clamp_input(scale, gimbal=at_top)[4] == 0.0
    assert clamp_input(-scale, gimbal=at_top)[4] == -scale[4]
    assert np.all(np.isfinite(clamp_input(np.full(6, np.nan), None)))


def test_mocap_store_refuses_old_and_non_finite_measurements() -> None:
    store = MocapSubjects(2)
    assert not store.seen_all()
    assert store.push(0, [1.0, 2.0, 0.9], stamp_s=1.0)
    assert not store.push(0, [5.0, 5.0, 0.9], stamp_s=0.5)
    assert not store.push(1, [np.nan, 0.0, 0.0], stamp_s=1.0)
    assert store.push(1, [0.0, 0.0, 0.9], stamp_s=1.0)
    fresh = store.fresh()
    assert fresh[0] == pytest.approx([1.0, 2.0, 0.9]) and fresh[1] is not None
    assert store.fresh() == [None, None]
    assert store.seen_all()
