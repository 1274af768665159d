"""The PyBullet world: inner-loop responses against docs/math.md's model, contacts, lifecycle,
determinism and the pinhole rendering."""

from __future__ import annotations

import json
import math
import pickle
import resource
import time

import numpy as np
import pybullet as pb
import pytest

from cinema_env.model import (
    DEFAULT_PARAMS,
    GIMBAL_PITCH,
    GIMBAL_YAW,
    GRAVITY_M_S2,
    PITCH,
    PX,
    PY,
    PZ,
    ROLL,
    U_GIMBAL_PITCH_RATE,
    U_GIMBAL_YAW_RATE,
    U_PITCH,
    U_ROLL,
    U_VZ,
    U_YAW_RATE,
    VX,
    VY,
    YAW,
    hover_state,
)
from cinema_env.scene import (
    ActorSpec,
    Box,
    Cylinder,
    DroneSpec,
    Scenario,
    Shot,
    WaypointMotion,
)
from cinema_env.sim import (
    World,
    bare_loop_steps_per_s,
    floor_loop_steps_per_s,
    render_view,
    world_loop_steps_per_s,
)
from cinema_env.sim.tick_plugin import TICK_PLUGIN_ENV

P = DEFAULT_PARAMS


def make_scenario(
    drone_positions: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 2.0),),
    n_actors: int = 0,
    obstacles: tuple[Box | Cylinder, ...] = (),
    control_hz: float = 30.0,
) -> Scenario:
    """A scenario with drones d0, d1, ... at the given positions and actors a0, a1, ..."""
    shot = Shot(rail_points=((0.0, 0.0, 2.0), (1.0, 0.0, 2.0)), framing=())
    drones = tuple(DroneSpec(f"d{j}", p, shot) for j, p in enumerate(drone_positions))
    actors = tuple(
        ActorSpec(f"a{k}", WaypointMotion(((0.0, 0.0, 0.9),))) for k in range(n_actors)
    )
    return Scenario("test", drones, actors, obstacles=obstacles, control_hz=control_hz)


def start(scenario: Scenario, actor_positions: np.ndarray | None = None, **state) -> World:
    """A World reset with hover states at the scenario's start positions (state overrides)."""
    world = World(scenario)
    states = np.array([hover_state(np.array(d.start_position)) for d in scenario.drones])
    for index, value in state.items():
        states[:, int(index)] = value
    actors = np.zeros((len(scenario.actors), 3)) if actor_positions is None else actor_positions
    world.reset(states, actors)
    return world


def fly(world: World, u: np.ndarray, n_steps: int) -> list[np.ndarray]:
    """Hold input u (M,6) with static actors for n control steps; states after each step."""
    k = len(world.scenario.actors)
    actors = np.array([[0.0, 5.0 + 2.0 * i, 0.9] for i in range(k)]).reshape(k, 3)
    out = []
    for _ in range(n_steps):
        world.step(u, actors, np.zeros((k, 3)))
        out.append(world.drone_states())
    return out


def command(**values: float) -> np.ndarray:
    """One drone's input (1,6) from named entries: vz, roll, pitch, yaw_rate, gp, gy."""
    names = {
        "vz": U_VZ, "roll": U_ROLL, "pitch": U_PITCH, "yaw_rate": U_YAW_RATE,
        "gp": U_GIMBAL_PITCH_RATE, "gy": U_GIMBAL_YAW_RATE,
    }
    u = np.zeros((1, 6))
    for name, value in values.items():
        u[0, names[name]] = value
    return u


# -- inner loop vs the model -------------------------------------------------------------------


def test_hover_holds_altitude_and_stays_level_for_10_s() -> None:
    world = start(make_scenario())
    states = np.array(fly(world, command(), 300))
    assert world.time_s == pytest.approx(10.0)
    assert np.max(np.abs(states[:, 0, PZ] - 2.0)) < 0.05
    assert np.max(np.abs(states[:, 0, [ROLL, PITCH]])) < 1e-3
    assert np.max(np.abs(states[:, 0, [PX, PY]])) < 0.01


@pytest.mark.parametrize(("axis", "u_index"), [(ROLL, U_ROLL), (PITCH, U_PITCH)])
def test_attitude_step_response_is_first_order_with_tau_a(axis: int, u_index: int) -> None:
    """Model: angle(t) = cmd (1 - exp(-tau_a t)); 63% at t = 1/tau_a = 0.2 s."""
    world = start(make_scenario(control_hz=240.0))
    u = np.zeros((1, 6))
    u[0, u_index] = step = math.radians(15.0)
    angle = np.array([s[0, axis] for s in fly(world, u, 480)])
    t = np.arange(1, 481) / 240.0
    t63 = t[np.argmax(angle >= (1 - math.exp(-1)) * step)]
    assert t63 == pytest.approx(1.0 / P.attitude_rate_per_s, rel=0.2)
    assert angle[-1] == pytest.approx(step, rel=0.02)
    assert np.max(angle) < 1.02 * step


def test_attitude_command_is_clipped_to_max_tilt() -> None:
    world = start(make_scenario())
    angle = fly(world, command(pitch=1.0), 60)[-1][0, PITCH]
    assert angle == pytest.approx(P.max_tilt_rad, rel=0.02)


def test_positive_pitch_accelerates_forward_and_positive_roll_to_the_right() -> None:
    """With yaw = 90 deg body +x is world +y and body -y (right) is world +x."""
    yaw = math.pi / 2
    world = start(make_scenario(), **{str(YAW): yaw})
    forward = fly(world, command(pitch=0.2), 30)[-1][0]
    assert forward[VY] > 0.5 and abs(forward[VX]) < 0.01 * forward[VY]
    world.reset(np.array([hover_state(np.array([0.0, 0.0, 2.0]), yaw)]), np.zeros((0, 3)))
    right = fly(world, command(roll=0.2), 30)[-1][0]
    assert right[VX] > 0.5 and abs(right[VY]) < 0.01 * right[VX]


def test_euler_signs_match_the_model_positive_pitch_is_nose_down() -> None:
    world = start(make_scenario(), **{str(ROLL): 0.1, str(PITCH): 0.2})
    full = world.drone_full_states()
    R = np.array(pb.getMatrixFromQuaternion(full.quaternion[0])).reshape(3, 3)
    # R = Rz(yaw) Ry(pitch) Rx(roll): body x (nose) has z = -sin(pitch) < 0; body y (left) is
    # raised by a positive roll, i.e. the right side goes down.
    assert R[2, 0] == pytest.approx(-math.sin(0.2))
    assert R[2, 1] == pytest.approx(math.cos(0.2) * math.sin(0.1))
    assert world.drone_states()[0, [ROLL, PITCH]] == pytest.approx([0.1, 0.2])


@pytest.mark.parametrize(("vz", "expected"), [(0.6, 0.6), (-0.4, -0.4), (5.0, 1.0)])
def test_vertical_speed_command_gives_that_climb_rate(vz: float, expected: float) -> None:
    """Commands beyond max_vertical_speed_m_s (1 m/s) are clipped to it."""
    world = start(make_scenario(drone_positions=((0.0, 0.0, 3.0),)))
    z = np.array([s[0, PZ] for s in fly(world, command(vz=vz), 60)])
    rate = (z[-1] - z[29]) / (30 / 30.0)
    assert rate == pytest.approx(expected, rel=0.02)
    assert world.drone_full_states().velocity[0, 2] == pytest.approx(expected, rel=0.02)


def test_yaw_rate_command_gives_that_rate() -> None:
    world = start(make_scenario())
    yaw = np.unwrap([s[0, YAW] for s in fly(world, command(yaw_rate=1.0), 60)])
    rate = (yaw[-1] - yaw[29]) / (30 / 30.0)
    assert rate == pytest.approx(1.0, rel=0.02)
    assert abs(world.drone_states()[0, PZ] - 2.0) < 0.02
    assert world.drone_full_states().body_rates[0] == pytest.approx([0.0, 0.0, 1.0], abs=0.02)


def test_hard_yaw_switching_at_full_tilt_costs_neither_altitude_nor_attitude() -> None:
    """Full roll and pitch with the yaw rate flipped between its limits every 0.1 s: yaw has
    the mixer's lowest priority, so the climb command still holds and the tilt stays within
    10 % of the command (before yaw desaturation the drone sank 0.8 m in 2 s)."""
    world = start(make_scenario())
    tilt, max_rate = world.params.max_tilt_rad, world.params.max_yaw_rate_rad_s
    states = []
    for k in range(60):
        yaw_rate = max_rate if (k // 3) % 2 == 0 else -max_rate
        states += fly(world, command(vz=0.2, roll=tilt, pitch=tilt, yaw_rate=yaw_rate), 1)
    heights = np.array([s[0, PZ] for s in states])
    assert heights[-1] - heights[0] == pytest.approx(0.2 * 59 / 30.0, abs=0.1)
    assert np.max(np.abs([s[0, [ROLL, PITCH]] for s in states])) < 1.1 * tilt


def test_terminal_speed_at_constant_tilt_is_g_tan_tilt_over_drag() -> None:
    """v_inf = g tan(tilt) / C; after 15 s = 6.5 / C the lag leaves exp(-6.5) < 0.2%."""
    tilt = math.radians(10.0)
    world = start(make_scenario(drone_positions=((0.0, 0.0, 3.0),)))
    final = fly(world, command(pitch=tilt), 450)[-1][0]
    expected = GRAVITY_M_S2 * math.tan(tilt) / P.drag_per_s
    assert final[VX] == pytest.approx(expected, rel=0.01)
    assert abs(final[PZ] - 3.0) < 0.05


def test_gimbal_is_rate_and_range_limited_and_stabilised() -> None:
    world = start(make_scenario())
    dt = 1 / 30.0
    first = fly(world, command(gp=10.0, gy=-10.0, roll=0.2), 1)[0][0]
    assert first[GIMBAL_PITCH] == pytest.approx(P.max_gimbal_rate_rad_s * dt)
    assert first[GIMBAL_YAW] == pytest.approx(-P.max_gimbal_rate_rad_s * dt)
    later = fly(world, command(gp=10.0, gy=-10.0, roll=0.2), 90)[-1][0]
    assert later[GIMBAL_PITCH] == pytest.approx(P.gimbal_pitch_range_rad[1])
    assert later[GIMBAL_YAW] == pytest.approx(P.gimbal_yaw_range_rad[0])
    back = fly(world, command(gp=-10.0, gy=10.0), 150)[-1][0]
    assert back[GIMBAL_PITCH] == pytest.approx(P.gimbal_pitch_range_rad[0])
    assert back[GIMBAL_YAW] == pytest.approx(P.gimbal_yaw_range_rad[1])


# -- contacts ----------------------------------------------------------------------------------


def collect(world: World, u: np.ndarray, n_steps: int, actor_path=None) -> list:
    """All collision events of n control steps; `actor_path(i)` gives (positions, velocities)."""
    k = len(world.scenario.actors)
    events = []
    for i in range(n_steps):
        positions, velocities = (
            actor_path(i) if actor_path else (np.zeros((k, 3)), np.zeros((k, 3)))
        )
        contacts = world.step(u, positions, velocities)
        pairs = [(e.drone, e.other_name) for e in contacts.events]
        assert len(pairs) == len(set(pairs)), "one event per drone/other pair per step"
        events.extend(contacts.events)
    return events


def test_flying_into_a_box_names_the_box() -> None:
    wall = Box(center=(2.0, 0.0, 2.0), half_extents=(0.2, 2.0, 2.0), name="wall")
    world = start(make_scenario(obstacles=(wall,)))
    events = collect(world, command(pitch=P.max_tilt_rad), 90)
    assert events, "the drone must hit the wall"
    first = events[0]
    assert (first.drone, first.other_kind, first.other_name) == (0, "obstacle", "wall")
    assert first.position[0] == pytest.approx(1.8, abs=0.05)
    assert 0.0 < first.time_s <= world.time_s


def test_descending_into_the_ground_names_the_ground() -> None:
    world = start(make_scenario(drone_positions=((0.0, 0.0, 0.5),)))
    events = collect(world, command(vz=-P.max_vertical_speed_m_s), 45)
    assert events and events[0].other_kind == "ground" and events[0].other_name == "ground"
    assert events[0].position[2] == pytest.approx(0.0, abs=0.01)


def test_a_walking_actor_hitting_a_hovering_drone_names_the_actor() -> None:
    scenario = make_scenario(drone_positions=((0.0, 0.0, 1.2),), n_actors=1)
    world = start(scenario, actor_positions=np.array([[2.0, 0.0, 0.9]]))
    speed = 1.0

    def path(i: int) -> tuple[np.ndarray, np.ndarray]:
        x = 2.0 - speed * (i + 1) / 30.0
        return np.array([[x, 0.0, 0.9]]), np.array([[-speed, 0.0, 0.0]])

    events = collect(world, command(), 60, path)
    assert events and (events[0].other_kind, events[0].other_name) == ("actor", "a0")
    # Contact when the capsule (radius 0.25) reaches the body's front face (x = 0.165).
    assert events[0].time_s == pytest.approx(
        (2.0 - 0.25 - P.body_half_extents_m[0]) / speed, abs=0.1
    )


def test_two_drones_colliding_name_each_other() -> None:
    world = start(make_scenario(drone_positions=((0.0, 0.0, 2.0), (1.0, 0.0, 2.0))))
    u = np.zeros((2, 6))
    u[0, U_PITCH] = P.max_tilt_rad
    events = collect(world, u, 60)
    named = {(e.drone, e.other_kind, e.other_name) for e in events}
    assert (0, "drone", "d1") in named and (1, "drone", "d0") in named


# -- lifecycle, pickling, determinism ----------------------------------------------------------


def test_no_client_before_reset_and_pickle_round_trip() -> None:
    scenario = make_scenario(n_actors=1)
    world = World(scenario)
    with pytest.raises(RuntimeError):
        _ = world.client
    clone = pickle.loads(pickle.dumps(world))
    assert clone.scenario == scenario and clone.params == world.params
    a = start(scenario)
    b = clone
    b.reset(np.array([hover_state(np.array([0.0, 0.0, 2.0]))]), np.zeros((1, 3)))
    fly(a, command(pitch=0.1, vz=0.2), 10)
    fly(b, command(pitch=0.1, vz=0.2), 10)
    assert np.array_equal(a.drone_states(), b.drone_states())
    a.close()
    b.close()


def test_same_inputs_give_bit_identical_states_in_two_worlds() -> None:
    scenario = make_scenario(
        drone_positions=((0.0, 0.0, 2.0), (3.0, 0.0, 2.0)), n_actors=2,
        obstacles=(Box((6.0, 0.0, 1.0), (0.5, 0.5, 1.0)),),
    )
    rng = np.random.default_rng(0)
    commands = rng.uniform(-1, 1, (90, 2, 6)) * P.input_scale
    runs = []
    for _ in range(2):
        world = start(scenario, actor_positions=np.array([[0.0, 3.0, 0.9], [0.0, -3.0, 0.9]]))
        trace = []
        velocities = np.array([[1.5, 0.0, 0.0], [1.5, 0.0, 0.0]])
        for i, u in enumerate(commands):
            x = 0.05 * (i + 1)
            world.step(u, np.array([[x, 3.0, 0.9], [x, -3.0, 0.9]]), velocities)
            trace.append(world.drone_states())
        runs.append(np.array(trace))
        world.close()
    assert np.array_equal(runs[0], runs[1])


def test_1000_resets_reuse_one_client_and_its_bodies() -> None:
    scenario = make_scenario(n_actors=1)
    world = start(scenario)
    client_id = world.client._client
    bodies = world.client.getNumBodies()
    for _ in range(1000):
        world.reset(np.array([hover_state(np.array([0.0, 0.0, 2.0]))]), np.zeros((1, 3)))
    assert world.client._client == client_id
    assert world.client.getNumBodies() == bodies
    world.close()
    assert not pb.isConnected(client_id)


@pytest.mark.slow
def test_1000_create_reset_close_cycles_leak_no_client_and_no_memory() -> None:
    scenario = make_scenario(n_actors=1)
    rss_kb = []
    ids = set()
    for i in range(1000):
        w = start(scenario)
        ids.add(w.client._client)
        w.close()
        if i in (99, 999):
            rss_kb.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    assert len(ids) <= 2, "a closed World must free its client slot"
    assert rss_kb[1] - rss_kb[0] < 20_000, "peak memory must stay flat (kB)"


def test_reset_round_trips_the_state_and_later_resets_are_fast() -> None:
    scenario = make_scenario(drone_positions=((0.0, 0.0, 2.0), (3.0, 1.0, 1.5)), n_actors=2)
    x0 = np.array([
        [0.0, 0.0, 2.0, 0.5, -0.2, 0.05, -0.1, 1.0, 0.3, -0.2],
        [3.0, 1.0, 1.5, 0.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.1],
    ])
    world = World(scenario)
    world.reset(x0, np.zeros((2, 3)))
    assert world.drone_states() == pytest.approx(x0, abs=1e-12)
    assert world.time_s == 0.0
    start_s = time.perf_counter()
    for _ in range(100):
        world.reset(x0, np.zeros((2, 3)))
    assert (time.perf_counter() - start_s) / 100 < 2e-3
    world.close()


def test_step_before_reset_raises() -> None:
    world = World(make_scenario())
    with pytest.raises(RuntimeError):
        world.step(np.zeros((1, 6)), np.zeros((0, 3)), np.zeros((0, 3)))


def test_bare_loop_reports_a_positive_rate() -> None:
    assert bare_loop_steps_per_s(make_scenario(n_actors=2), 20) > 0.0


def test_floor_loop_reports_a_positive_rate() -> None:
    assert floor_loop_steps_per_s(make_scenario(n_actors=2), 20) > 0.0


def test_world_loop_reports_a_positive_rate() -> None:
    assert world_loop_steps_per_s(make_scenario(n_actors=2), 20) > 0.0


def test_bench_env_prints_its_json_rows(capfd: pytest.CaptureFixture[str]) -> None:
    from scenarios.cli import main

    assert main(["bench-env", "--json", "--steps", "20", "--drones", "1,2"]) == 0
    rows = json.loads(capfd.readouterr().out)["results"]
    assert [(r["drones"], r["actors"]) for r in rows] == [(1, 2), (2, 2)]
    for row in rows:
        for key in ("env_steps_per_s", "bare_steps_per_s", "reset_ms", "floor_steps_per_s",
                    "world_steps_per_s", "env_median_us", "env_cpu_us"):
            assert row[key] > 0.0
        assert row["ratio"] == pytest.approx(row["env_steps_per_s"] / row["bare_steps_per_s"],
                                             abs=1e-3)


def test_bench_env_repeats_report_medians_and_bad_arguments_are_named(
    capfd: pytest.CaptureFixture[str],
) -> None:
    from scenarios.bench_env import median_row
    from scenarios.cli import main

    runs = [
        {"drones": 4, "actors": 2, "env_steps_per_s": e, "bare_steps_per_s": b,
         "floor_steps_per_s": 3.0 * k, "world_steps_per_s": 5.0 * k, "reset_ms": r,
         "env_median_us": 7.0 * k, "env_cpu_us": 11.0 * k,
         "ratio": 0.0, "floor_ratio": 0.0, "world_ratio": 0.0}
        for k, (e, b, r) in enumerate([(400.0, 1000.0, 0.3), (100.0, 900.0, 0.9),
                                        (300.0, 1100.0, 0.5)], start=1)
    ]
    row = median_row(runs)
    assert (row["env_steps_per_s"], row["bare_steps_per_s"], row["reset_ms"]) == (
        300.0, 1000.0, 0.5
    )
    assert (row["env_median_us"], row["env_cpu_us"]) == (14.0, 22.0)
    assert (row["ratio"], row["floor_ratio"], row["world_ratio"]) == (0.3, 0.006, 0.01)
    assert main(["bench-env", "--json", "--steps", "10", "--drones", "1", "--repeats", "2"]) == 0
    assert len(json.loads(capfd.readouterr().out)["results"]) == 1
    for argv, named in ((["--repeats", "0"], "--repeats: must be >= 1, got 0"),
                        (["--drones", "four"], "--drones: item 'four': expected an integer")):
        assert main(["bench-env", *argv]) == 2
        assert named in capfd.readouterr().err


def test_tick_plugin_worlds_in_one_process_do_not_share_state() -> None:
    """Two plugin worlds of the same team size (one library, two slots and client handles)
    stepped in turn give exactly what each gives alone."""
    scenario = make_scenario(drone_positions=((0.0, 0.0, 2.0), (3.0, 0.0, 2.0)), n_actors=1)
    u_max = np.asarray(P.input_scale)

    def drive(world: World, seed: int, k: int) -> np.ndarray:
        u = np.random.default_rng(seed * 1000 + k).uniform(-0.5, 0.5, (2, 6)) * u_max
        world.step(u, np.array([[1.0, 0.03 * k, 0.9]]), np.array([[0.0, 0.9, 0.0]]))
        return world.drone_states()

    first, second = start(scenario), start(scenario)
    if first._tick is None or second._tick is None:
        pytest.skip("the tick plugin does not build here (no C++ compiler or another pybullet)")
    assert first._tick.slot != second._tick.slot
    together = [(drive(first, 1, k), drive(second, 2, k)) for k in range(60)]
    first.close()
    second.close()
    for index, seed in enumerate((1, 2)):
        alone = start(scenario)
        for k in range(60):
            np.testing.assert_array_equal(drive(alone, seed, k), together[k][index])
        alone.close()


# -- rendering ---------------------------------------------------------------------------------


def camera_rotation(yaw: float, pitch_down: float) -> np.ndarray:
    """R_world_from_optical: columns right, down, forward for a camera heading `yaw` that looks
    `pitch_down` below the horizon."""
    cp, sp, cy, sy = math.cos(pitch_down), math.sin(pitch_down), math.cos(yaw), math.sin(yaw)
    forward = np.array([cp * cy, cp * sy, -sp])
    right = np.array([sy, -cy, 0.0])
    return np.column_stack([right, np.cross(forward, right), forward])


def test_rendered_pixel_matches_the_pinhole_projection() -> None:
    targets = [(4.0, 0.5, 1.0), (5.0, -1.2, 2.2), (3.5, 1.0, 0.4)]
    markers = tuple(
        Box(center=c, half_extents=(0.04, 0.04, 0.04), name=f"m{i}") for i, c in enumerate(targets)
    )
    world = start(make_scenario(drone_positions=((-5.0, -5.0, 1.0),), obstacles=markers))
    width, height, fx, fy, cx, cy = 200, 150, 160.0, 150.0, 93.0, 70.0
    position = np.array([0.0, 0.2, 1.5])
    R = camera_rotation(yaw=0.1, pitch_down=0.15)
    rgb, seg = render_view(world.client, position, R, fx, fy, cx, cy, width, height)
    assert rgb.shape == (height, width, 3) and rgb.dtype == np.uint8
    assert seg.shape == (height, width) and seg.dtype == np.int32
    ids = {info.name: uid for uid, info in world.bodies.items()}
    for i, target in enumerate(targets):
        ray = R.T @ (np.array(target) - position)
        expected = np.array([fx * ray[0] / ray[2] + cx, fy * ray[1] / ray[2] + cy])
        rows, cols = np.nonzero(seg == ids[f"m{i}"])
        assert len(rows) > 0, f"marker {i} must be visible"
        seen = np.array([cols.mean() + 0.5, rows.mean() + 0.5])  # pixel centres
        assert np.linalg.norm(seen - expected) < 2.0


@pytest.mark.parametrize("gimbal_yaw", [P.gimbal_yaw_range_rad[0], 0.0, P.gimbal_yaw_range_rad[1]])
def test_drone_camera_is_not_blocked_by_its_own_body(gimbal_yaw: float) -> None:
    """Bebop-like 80 degree horizontal field of view, gimbal at its lowest pitch."""
    world = start(make_scenario())
    own = world.drone_body_ids[0]
    R = camera_rotation(yaw=gimbal_yaw, pitch_down=P.gimbal_pitch_range_rad[1])
    f = 107.0 / math.tan(math.radians(40.0))
    lens = world.lens_position(0)
    _, seg = render_view(world.client, lens, R, f, f, 107.0, 60.0, 214, 120, near=0.01)
    assert not np.any(seg == own)
    assert np.any(seg == next(u for u, b in world.bodies.items() if b.kind == "ground"))
    # Control: the same camera raised 0.3 m above the lens does see the drone below it.
    _, seg = render_view(world.client, lens + [0, 0, 0.3], R, f, f, 107.0, 60.0, 214, 120)
    assert np.any(seg == own)


# -- the physics loop in PyBullet's tick -------------------------------------------------------


def test_tick_plugin_steps_bit_identically_to_the_python_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Two worlds alive at once, one stepping in the plugin and one in Python: the same drone
    states (gimbals driven beyond their rate limit into their range limits, inputs beyond the
    box clipped), velocities, inner-loop buffers and collision events (a drone hitting
    another, the ground and an actor walking into it) at every step."""
    scenario = make_scenario(
        drone_positions=((0.0, 0.0, 2.0), (0.6, 0.0, 2.0), (3.0, 3.0, 1.0)), n_actors=2
    )
    worlds = {}
    for mode in ("plugin", "python"):
        monkeypatch.setenv(TICK_PLUGIN_ENV, "" if mode == "plugin" else "off")
        worlds[mode] = start(scenario, np.array([[3.0, 1.0, 0.9], [8.0, 8.0, 0.9]]))
    if worlds["plugin"]._tick is None:
        pytest.skip("the tick plugin does not build here (no C++ compiler or another pybullet)")
    assert worlds["python"]._tick is None
    rng = np.random.default_rng(0)
    u_max = np.asarray(P.input_scale)
    events = {mode: [] for mode in worlds}
    for k in range(90):
        u = rng.uniform(-0.3, 0.3, (3, 6)) * u_max
        u[:, 4:6] = np.sign(np.sin(k / 15.0 + np.arange(3)))[:, None] * 1.5 * u_max[4:6]
        u[0, 2], u[1, 2] = 0.3 * u_max[2], -0.3 * u_max[2]  # drones 0 and 1 pitch apart, then
        if k > 20:  # everything sinks to the ground
            u[:, 0] = -u_max[0]
        actors = np.array([[3.0, 3.0 - 0.05 * k, 0.9], [8.0, 8.0, 0.9]])
        for mode, world in worlds.items():
            contacts = world.step(u, actors, np.array([[0.0, -1.5, 0.0], [0.0, 0.0, 0.0]]))
            events[mode].extend(
                (e.drone, e.other_kind, e.other_name, e.time_s, tuple(e.position))
                for e in contacts.events
            )
        plugin, python = worlds["plugin"], worlds["python"]
        np.testing.assert_array_equal(plugin.drone_states(), python.drone_states())
        np.testing.assert_array_equal(plugin.drone_velocities(), python.drone_velocities())
        np.testing.assert_array_equal(plugin._loops.wrenches, python._loops.wrenches)
    assert events["plugin"] == events["python"]
    assert {kind for _, kind, *_ in events["python"]} == {"actor", "drone", "ground"}
    for world in worlds.values():
        world.close()


def test_tick_plugin_skips_the_contact_query_only_while_every_drone_is_clear(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The plugin queries no contacts in a physics step where every drone is clear of the
    ground, the obstacles, the actors and each other, and the same collision events and states
    as the Python loop (which queries every step) come out: one drone flies into a wall, the
    other hovers beside an actor and then sinks to the ground."""
    wall = Box(center=(2.0, 0.0, 2.0), half_extents=(0.2, 2.0, 2.0), name="wall")
    scenario = make_scenario(
        drone_positions=((-3.0, 0.0, 2.0), (-4.0, 5.0, 1.5)), n_actors=1, obstacles=(wall,)
    )
    actors, still = np.array([[-4.0, 6.5, 0.9]]), np.zeros((1, 3))
    worlds = {}
    for mode in ("plugin", "python"):
        monkeypatch.setenv(TICK_PLUGIN_ENV, "" if mode == "plugin" else "off")
        worlds[mode] = start(scenario, actors)
    plugin = worlds["plugin"]._tick
    if plugin is None:
        pytest.skip("the tick plugin does not build here (no C++ compiler or another pybullet)")
    u = np.zeros((2, 6))
    u[0, U_PITCH] = P.max_tilt_rad
    events = {mode: [] for mode in worlds}
    queries = []
    for k in range(120):
        u[1, U_VZ] = -P.max_vertical_speed_m_s if k >= 40 else 0.0
        for mode, world in worlds.items():
            contacts = world.step(u, actors, still)
            events[mode].extend(
                (e.drone, e.other_kind, e.other_name, e.time_s, tuple(e.position))
                for e in contacts.events
            )
        queries.append(plugin.contact_queries)
        np.testing.assert_array_equal(
            worlds["plugin"].drone_states(), worlds["python"].drone_states()
        )
    assert events["plugin"] == events["python"]
    assert {kind for _, kind, *_ in events["python"]} == {"obstacle", "ground"}
    assert queries[9] == 0, "both drones are far from everything for the first steps"
    assert 0 < queries[-1] < 120 * scenario.substeps
    for world in worlds.values():
        world.close()


def test_tick_plugin_finds_every_contact_of_random_near_misses(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Drones started at random around a box, a pillar, an actor, the ground and each other,
    with random inputs: the plugin (which skips the contact query while every drone is clear)
    reports exactly the Python loop's events and states, over runs that both hit and miss."""
    obstacles = (
        Box(center=(1.0, 0.0, 1.0), half_extents=(0.3, 0.3, 1.0), name="box"),
        Cylinder(base_center=(-1.0, 0.0, 0.0), radius_m=0.3, height_m=2.0, name="pillar"),
    )
    scenario = make_scenario(
        drone_positions=((0.0, 1.0, 1.0), (0.0, -1.0, 1.0)), n_actors=1, obstacles=obstacles
    )
    worlds = {}
    for mode in ("plugin", "python"):
        monkeypatch.setenv(TICK_PLUGIN_ENV, "" if mode == "plugin" else "off")
        worlds[mode] = start(scenario, np.zeros((1, 3)))  # (the client is made on reset)
    plugin = worlds["plugin"]._tick
    if plugin is None:
        pytest.skip("the tick plugin does not build here (no C++ compiler or another pybullet)")
    rng = np.random.default_rng(7)
    u_max = np.asarray(P.input_scale)
    kinds = set()
    low, high = (-3.0, -3.0, 0.05), (3.0, 3.0, 2.5)
    for trial in range(40):
        first = rng.uniform(low, high)
        if trial % 4 == 0:  # low over the ground
            first[2] = rng.uniform(0.05, 0.4)
        second = (
            first + rng.uniform((-0.7, -0.7, -0.3), (0.7, 0.7, 0.3)) if trial % 2
            else rng.uniform(low, high)
        )
        second[2] = max(second[2], 0.05)
        starts = np.array([hover_state(first), hover_state(second)])
        actor = np.array([[rng.uniform(-0.5, 0.5), rng.uniform(-1.0, 1.0), 0.9]])
        inputs = rng.uniform(-1.0, 1.0, (2, 6)) * u_max
        if trial % 4 == 0:
            inputs[0, U_VZ] = -u_max[U_VZ]
        events = {}
        for mode, world in worlds.items():
            world.reset(starts, actor)
            found = []
            for _ in range(6):
                contacts = world.step(inputs, actor, np.zeros((1, 3)))
                found.extend(
                    (e.drone, e.other_kind, e.other_name, e.time_s, tuple(e.position))
                    for e in contacts.events
                )
            events[mode] = found
        np.testing.assert_array_equal(
            worlds["plugin"].drone_states(), worlds["python"].drone_states()
        )
        assert events["plugin"] == events["python"]
        kinds.update(kind for _, kind, *_ in events["python"])
    assert kinds >= {"obstacle", "actor", "ground", "drone"}
    assert 0 < plugin.contact_queries < 40 * 6 * scenario.substeps
    for world in worlds.values():
        world.close()
