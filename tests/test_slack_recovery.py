"""Slack recovery: which plans a drone inside a keep-out region flies, when the alarm rises,
and the MPCC with static obstacles in closed loop (the PyBullet env as the plant)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import cinema_env
from cinema_env.costs import DRONE_ELLIPSOID, ellipsoid_value
from cinema_env.model import DEFAULT_PARAMS
from cinema_env.obstacles import obstacle_rows, signed_distance, signed_distances
from cinema_env.shotfile import load
from controllers.mpcc import MPCCPolicy
from controllers.mpcc_obstacles import OBSTACLE_SLACK_SCALE_M, clearance_m
from controllers.mpcc_problem import NZ, MPCCProblem, ProblemConfig, augmented_step
from controllers.slack_recovery import SlackMonitor, SlackRules

RULES = SlackRules()


def _monitor() -> SlackMonitor:
    return SlackMonitor(RULES, dt_s=0.1, control_period_s=1 / 30)


def test_a_plan_that_leads_out_is_accepted_and_one_that_goes_deeper_is_not() -> None:
    monitor = _monitor()
    assert monitor.judge(np.r_[0.1, 0.2, 0.3, np.full(17, 2.0)])  # late trouble: re-planned
    assert monitor.judge(np.r_[0.74, 0.6, 0.38, 0.01, np.zeros(16)])
    assert not monitor.judge(np.r_[0.5, 0.6, 0.7, np.zeros(17)])  # grows in the judged stages
    assert not monitor.judge(np.full(20, 0.7))  # never out within recovery_s (10 stages)
    assert not monitor.judge(np.r_[np.nan, np.zeros(19)])
    monitor.update(True, np.r_[0.2, np.zeros(19)])
    assert not monitor.judge(np.r_[0.9, 0.8, 0.7, np.zeros(17)])  # deeper than the last by 0.7


def test_the_alarm_rises_only_when_the_trouble_persists() -> None:
    monitor = _monitor()
    alarms = [monitor.update(False, np.zeros(20)) for _ in range(RULES.alarm_after)]
    assert alarms == [False] * (RULES.alarm_after - 1) + [True]
    assert not monitor.update(True, np.zeros(20))  # an accepted clean plan clears it

    stuck = _monitor()
    alarms = [stuck.update(True, np.r_[0.8, np.zeros(19)]) for _ in range(RULES.alarm_after)]
    assert alarms[-1] and not any(alarms[:-1])

    leaving = _monitor()
    depths = 0.9 - 0.02 * np.arange(20)  # shrinking by more than `shrink` per step
    assert not any(leaving.update(True, np.r_[d, np.zeros(19)]) for d in depths)
    assert leaving.inside

    slow = _monitor()
    steps = int(RULES.max_inside_s * 30) + 1
    alarms = [slow.update(True, np.r_[0.5 - 1e-4 * k, np.zeros(19)]) for k in range(steps)]
    assert alarms[-1] and not any(alarms[:-1])


def test_bad_rules_are_named() -> None:
    with pytest.raises(ValueError, match="recovery_s"):
        SlackRules(recovery_s=0.0)


def test_keep_out_rows_are_the_scaled_signed_distance_plus_the_stage_slack(
    rng: np.random.Generator
) -> None:
    config = ProblemConfig(1, 0, horizon=4, n_obstacles=2)
    problem = MPCCProblem(config, gap_sign=1.0)
    rows = obstacle_rows(load("pillar_gallery").obstacles)[:2]
    w, p = rng.normal(size=problem.n_w), rng.normal(size=problem.layout.size)
    p[problem.layout.slices["obstacles"]] = rows.ravel()
    g = np.asarray(ca.Function("g", [problem.w, problem.p], [problem.g])(w, p)).ravel()
    # stage 0's rows follow its gaps, path0 and the subject ellipsoid (no first fraction)
    zeta = w[problem.input_index[0, -1]]
    z_next = np.asarray(augmented_step(
        w[problem.state_index[0]], w[problem.input_index[0]], config.dt_s, config.params
    )).ravel()
    expected = [
        (signed_distance(z_next[:3], row) - clearance_m(DEFAULT_PARAMS)) / OBSTACLE_SLACK_SCALE_M
        + zeta for row in rows
    ]
    start = 2 * NZ + config.n_ellipsoids
    np.testing.assert_allclose(g[start : start + 2], expected, rtol=1e-9)
    assert problem.ng_per_stage[:2] == [NZ + 3, 3]


def _fly(name: str, steps: int, seed: int = 0) -> tuple[dict[str, np.ndarray], list, MPCCPolicy]:
    scenario = load(name)
    env = cinema_env.parallel_env(scenario)
    policy = MPCCPolicy(scenario)
    observations, _ = env.reset(seed=seed)
    policy.reset(seed)
    positions: dict[str, list[np.ndarray]] = {a: [] for a in env.agents}
    stats = []
    for _ in range(steps):
        observations, _, terminations, _, infos = env.step(policy.act(observations))
        assert not any(terminations.values()), "a collision or a flight-volume exit"
        stats.append(dict(policy.last_stats))
        for agent, info in infos.items():
            positions[agent].append(info["true_state"][:3])
    env.close()
    return {a: np.array(p) for a, p in positions.items()}, stats, policy


def test_two_drones_started_inside_each_others_ellipsoids_separate_within_a_second() -> None:
    positions, stats, _ = _fly("close_start", 45)
    values = np.array([
        ellipsoid_value(a, b, DRONE_ELLIPSOID)
        for a, b in zip(positions["drone_0"], positions["drone_1"], strict=True)
    ])
    assert values[0] < 0.5
    assert np.argmax(values >= 1.0) <= 30 and np.all(values[30:] >= 1.0)
    troubled = sum(any(s.fallback != "none" or s.alarm for s in step.values()) for step in stats)
    assert troubled <= 45


def test_a_rail_through_a_pillar_is_flown_around_it() -> None:
    positions, _, _ = _fly("dolly_pillar", 360)
    rows = obstacle_rows(load("dolly_pillar").obstacles)
    distances = signed_distances(positions["drone_0"], rows)
    assert positions["drone_0"][-1, 0] > 7.0  # past the pillar at x = 6 m
    assert distances.min() > DEFAULT_PARAMS.bounding_radius_m
