"""The PettingZoo env and the registered Gymnasium env: API, determinism, terminations, edits."""

from __future__ import annotations

import pickle
import resource
import warnings

import gymnasium
import numpy as np
import pybullet
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import cinema_env
from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import (
    ActorSpec,
    DroneSpec,
    FlightVolume,
    FramingTarget,
    RailChange,
    Scenario,
    Shot,
    WaypointMotion,
)

DEFAULT_VOLUME = FlightVolume()


def straight_shot(
    start=(0.0, -4.0, 2.0), duration_s=5.0, volume=DEFAULT_VOLUME, events=()
) -> Scenario:
    """One drone on a 12 m straight rail 4 m beside an actor walking along it."""
    rail = (start, (start[0] + 6.0, start[1], start[2]), (start[0] + 12.0, start[1], start[2]))
    drone = DroneSpec("cam", start, Shot(rail, (FramingTarget(0, (428.0, 240.0), 4.0),), 0.5),
                      start_yaw_rad=np.pi / 2)
    actor = ActorSpec("walker", WaypointMotion(((0.0, 0.0, 0.9), (12.0, 0.0, 0.9)), (1.0,)))
    return Scenario("straight", (drone,), (actor,), duration_s=duration_s, flight_volume=volume,
                    events=events)


def zeros(env: CinemaParallelEnv) -> dict[str, np.ndarray]:
    return {a: np.zeros(6, dtype=np.float32) for a in env.agents}


def test_parallel_api() -> None:
    env = cinema_env.parallel_env()
    assert len(env.possible_agents) == 2 and len(env.scenario.actors) == 2
    assert env.observation_space("drone_0") is env.observation_space("drone_0")
    parallel_api_test(env, num_cycles=1000)
    env.close()


def test_gymnasium_check_env_without_warnings() -> None:
    env = gymnasium.make(cinema_env.SINGLE_DRONE_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_aec_form_steps() -> None:
    aec = cinema_env.env("dolly")
    aec.reset(seed=3)
    for agent in aec.agent_iter(max_iter=10):
        observation, reward, termination, truncation, info = aec.last()
        aec.step(None if termination or truncation else np.zeros(6, dtype=np.float32))
        assert observation.shape == aec.observation_space(agent).shape
    aec.close()


def test_same_seed_same_actions_bit_identical_episode() -> None:
    def rollout() -> list[np.ndarray]:
        env = cinema_env.parallel_env("house")
        observations, _ = env.reset(seed=11)
        rng = np.random.default_rng(0)
        trace = [np.concatenate(list(observations.values()))]
        while env.agents and len(trace) < 150:
            actions = {a: rng.uniform(-0.3, 0.3, 6).astype(np.float32) for a in env.agents}
            observations, rewards, *_ = env.step(actions)
            trace.append(np.concatenate([*observations.values(), list(rewards.values())]))
        env.close()
        return trace

    first, second = rollout(), rollout()
    assert len(first) == len(second) == 150
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


def test_different_seeds_give_different_sensor_noise() -> None:
    env = cinema_env.parallel_env("dolly")
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert not np.array_equal(a["drone_0"], b["drone_0"])


def test_observation_fields_name_the_truth() -> None:
    env = CinemaParallelEnv(straight_shot())
    observations, _ = env.reset(seed=0)
    observations, rewards, _, _, infos = env.step(zeros(env))
    fields = env.layout.split(observations["drone_0"])
    truth = infos["drone_0"]["true_state"]
    np.testing.assert_allclose(fields["position"], truth[:3], atol=1e-5)
    np.testing.assert_allclose(fields["attitude"], truth[5:8], atol=1e-5)
    np.testing.assert_allclose(fields["framing"][0], [428, 240, 4, 1, 1])
    assert fields["beta"][0] == pytest.approx(0.5)
    assert fields["rail_length"][0] == pytest.approx(12.0, rel=1e-3)
    subject_estimate = fields["subjects"][0, :3] + fields["position"]
    assert np.linalg.norm(subject_estimate - np.array([0.0, 0.0, 0.9])) < 0.2
    assert rewards["drone_0"] == pytest.approx(-infos["drone_0"]["costs"]["total"])


def test_hover_action_holds_the_drone() -> None:
    env = CinemaParallelEnv(straight_shot())
    env.reset(seed=0)
    for _ in range(60):
        _, _, _, _, infos = env.step(zeros(env))
    assert np.linalg.norm(infos["drone_0"]["true_state"][:3] - [0.0, -4.0, 2.0]) < 0.05


def test_ground_collision_terminates_and_names_the_ground() -> None:
    env = CinemaParallelEnv(straight_shot(start=(0.0, -4.0, 0.6)))
    env.reset(seed=0)
    down = {"drone_0": np.array([-1.0, 0, 0, 0, 0, 0], dtype=np.float32)}
    for _ in range(60):
        _, rewards, terminations, truncations, infos = env.step(down)
        if terminations["drone_0"]:
            break
    assert terminations["drone_0"] and not truncations["drone_0"]
    assert {e.other_kind for e in infos["drone_0"]["collisions"]} == {"ground"}
    assert rewards["drone_0"] <= -env.weights.collision_penalty
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step(down)


def test_leaving_the_flight_volume_terminates() -> None:
    volume = FlightVolume((-20.0, -20.0, 0.0), (20.0, 20.0, 2.5))
    env = CinemaParallelEnv(straight_shot(volume=volume))
    env.reset(seed=0)
    up = {"drone_0": np.array([1.0, 0, 0, 0, 0, 0], dtype=np.float32)}
    for _ in range(90):
        _, rewards, terminations, _, infos = env.step(up)
        if terminations["drone_0"]:
            break
    assert terminations["drone_0"] and infos["drone_0"]["left_volume"]
    assert infos["drone_0"]["true_state"][2] > 2.5
    assert rewards["drone_0"] <= -env.weights.collision_penalty


def test_truncation_at_the_duration_marks_time_limit() -> None:
    env = CinemaParallelEnv(straight_shot(duration_s=1.0))
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terminations, truncations, infos = env.step(zeros(env))
        steps += 1
    assert steps == 30
    assert truncations["drone_0"] and not terminations["drone_0"]
    assert infos["drone_0"]["TimeLimit.truncated"]


def test_live_rail_change_changes_the_next_observation() -> None:
    edited, twin = CinemaParallelEnv(straight_shot()), CinemaParallelEnv(straight_shot())
    edited.reset(seed=5)
    twin.reset(seed=5)
    new_rail = [(0.0, -6.0, 2.5), (6.0, -7.0, 2.5), (12.0, -6.0, 2.5)]
    edited.set_rail("drone_0", new_rail)
    edited.set_beta("drone_0", 0.0)
    edited.set_framing("drone_0", [FramingTarget(0, (300.0, 200.0), 5.0)])
    a, *_ = edited.step(zeros(edited))
    b, *_ = twin.step(zeros(twin))
    fa, fb = edited.layout.split(a["drone_0"]), twin.layout.split(b["drone_0"])
    assert not np.allclose(fa["rail_params"], fb["rail_params"])
    np.testing.assert_allclose(fa["rail_closest"] + fa["position"], [0.0, -6.0, 2.5], atol=0.15)
    assert fa["beta"][0] == 0.0 and fa["framing"][0, 0] == 300.0
    np.testing.assert_array_equal(fa["position"], fb["position"])


def test_timed_rail_event_applies_at_its_time() -> None:
    new_rail = ((0.0, -5.0, 2.0), (12.0, -5.0, 2.0))
    env = CinemaParallelEnv(straight_shot(events=(RailChange(0.5, 0, new_rail),)))
    env.reset(seed=0)
    lengths = []
    for _ in range(20):
        _, _, _, _, infos = env.step(zeros(env))
        lengths.append(infos["drone_0"]["metrics"]["contour_error_m"])
    assert lengths[13] < 1e-2 and lengths[15] == pytest.approx(1.0, abs=0.05)


def test_bad_actions_are_named() -> None:
    env = CinemaParallelEnv(straight_shot())
    env.reset(seed=0)
    with pytest.raises(ValueError, match="drone_0.*entry 0 \\(vz\\) is nan"):
        env.step({"drone_0": np.array([np.nan, 0, 0, 0, 0, 0])})
    with pytest.raises(ValueError, match="drone_0.*shape"):
        env.step({"drone_0": np.zeros(4)})
    with pytest.raises(ValueError, match="missing action"):
        env.step({})
    with pytest.raises(TypeError, match="drone_0.*not real numbers"):
        env.step({"drone_0": ["up", 0, 0, 0, 0, 0]})
    with pytest.raises(TypeError, match="drone_0.*is None"):
        env.step({"drone_0": None})
    with pytest.raises(ValueError, match="render_mode"):
        CinemaParallelEnv(straight_shot(), render_mode="video")


def test_thousand_resets_leak_no_clients_or_memory() -> None:
    env = cinema_env.parallel_env("house")
    env.reset(seed=0)
    env.step({a: np.zeros(6) for a in env.agents})
    for seed in range(100):
        env.reset(seed=seed)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for seed in range(900):
        env.reset(seed=seed)
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    connected_before_close = sum(pybullet.isConnected(i) for i in range(64))
    assert rss_after - rss_before < 20_000  # kB
    env.close()
    assert sum(pybullet.isConnected(i) for i in range(64)) == connected_before_close - 1


def test_pickling_round_trips_before_and_after_reset() -> None:
    """Unpickled before and after a reset (and mid-episode), an env runs the same episode as
    the original: observations, rewards and the actors' true positions, step for step."""
    env = cinema_env.parallel_env("house")
    fresh = pickle.loads(pickle.dumps(env))
    env.reset(seed=4)
    env.step({a: np.full(6, 0.2, dtype=np.float32) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    runs = []
    for e in (env, fresh, copy):
        observations, _ = e.reset(seed=4)
        trace = [observations]
        for k in range(40):
            step = e.step({a: np.full(6, 0.1 * np.sin(k), dtype=np.float32) for a in e.agents})
            trace.append((step[0], step[1], step[4]["drone_0"]["metrics"]["framing_error_px"]))
        trace.append(e.world.drone_states())
        trace.append(e.world.actor_targets.copy())
        runs.append(pickle.dumps(trace))
    assert runs[0] == runs[1] == runs[2]
    for e in (env, fresh, copy):
        e.close()


def test_rgb_array_frame_tiles_overview_and_onboard_views() -> None:
    env = cinema_env.parallel_env("dolly", render_mode="rgb_array", render_width_px=160)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (90, 160 * 2, 3)
    assert frame[:90, :160].std() > 5 and frame[:90, 160:].std() > 5
    env.close()


def test_an_early_end_costs_every_drone_the_steps_it_loses() -> None:
    env = CinemaParallelEnv("two_drone_visibility")
    bound, penalty = env.weights.step_cost_bound, env.weights.collision_penalty
    total_steps = round(env.scenario.duration_s * env.scenario.control_hz)
    env.reset(seed=0)
    down = {"drone_0": np.array([-1.0, 0, 0, 0, 0, 0], dtype=np.float32),
            "drone_1": np.zeros(6, dtype=np.float32)}
    flown = 0
    while env.agents:
        _, rewards, terminations, _, infos = env.step(down)
        flown += 1
        if not terminations["drone_0"]:
            for agent in rewards:  # a step that does not end the take: minus its clipped cost
                assert rewards[agent] == -min(infos[agent]["costs"]["total"], bound)
    assert terminations["drone_0"] and flown < total_steps
    lost = bound * (total_steps - flown)
    for agent, collided in (("drone_0", True), ("drone_1", False)):
        cost = min(infos[agent]["costs"]["total"], bound)
        expected = -cost - lost - (penalty if collided else 0.0)
        assert rewards[agent] == pytest.approx(expected, rel=1e-12)
    # Flying on could have cost at most `bound` a step: the early end is worse for both.
    assert all(r < -lost + 1e-9 for r in rewards.values())


def test_every_step_costs_at_most_the_bound() -> None:
    env = CinemaParallelEnv(straight_shot(duration_s=2.0))
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    while env.agents:
        action = {"drone_0": rng.uniform(-0.3, 0.3, 6).astype(np.float32)}
        _, rewards, terminations, _, _ = env.step(action)
        if not terminations["drone_0"]:
            assert -env.weights.step_cost_bound <= rewards["drone_0"] <= 0.0
