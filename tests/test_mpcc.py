"""The MPCC on the paper's model as the plant: framing, rails, separation, fallbacks, rebuilds.

`ModelLoop` flies drones with `discrete_step` at the control rate and builds their observations
with `cinema_env.observation.build_observation`, the function the env uses; subjects walk at
constant velocity and their estimates are exact.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

from cinema_env.camera import BEBOP2_INTRINSICS, camera_rotation, project
from cinema_env.costs import (
    DEFAULT_WEIGHTS,
    DRONE_ELLIPSOID,
    OTHER_ROWS,
    SUBJECT_ELLIPSOID,
    ellipsoid_value,
    other_row,
    stage_cost_terms,
    stage_residuals,
    targets_array,
)
from cinema_env.env import CinemaParallelEnv
from cinema_env.model import DEFAULT_PARAMS, action_to_input, discrete_step, hover_state
from cinema_env.observation import DroneView, ObservationLayout, build_observation
from cinema_env.rails import VirtualRail, local_rail
from cinema_env.scene import (
    ActorSpec,
    DroneSpec,
    FramingTarget,
    Scenario,
    Shot,
    WaypointMotion,
)
from cinema_env.shotfile import load
from cinema_env.visibility import sphere_in_image
from cinema_env.zoom import ZoomSpec
from controllers.mpcc import MPCCPolicy
from controllers.mpcc_problem import (
    THETA,
    THETA_DOT,
    ZOOM,
    MPCCProblem,
    ProblemConfig,
)
from controllers.mpcc_solvers import RTISolver

CONTROL_HZ = 30.0


def lockstep_mpcc(scenario: Scenario, **options: Any) -> MPCCPolicy:
    """The MPCC without a solve-time budget: these tests judge its plans, which then do not
    depend on how fast a (loaded) machine solves them (fatrop and ipopt take 5-70 ms)."""
    return MPCCPolicy(scenario, solve_budget_s=math.inf, **options)


def make_scenario(rails: list[np.ndarray], framing: tuple[FramingTarget, ...], n_subjects: int,
                  beta: float = 1.0, yaw: float = math.pi / 2) -> Scenario:
    """Drones starting at their rails' first points; subjects' scripted motion is unused."""
    actors = tuple(
        ActorSpec(f"actor_{k}", WaypointMotion(((0.0, 0.0, 0.9), (1.0, 0.0, 0.9))))
        for k in range(n_subjects)
    )
    drones = tuple(
        DroneSpec(
            f"drone_{i}", tuple(rail[0]), Shot(tuple(map(tuple, rail)), framing, beta),
            start_yaw_rad=yaw,
        )
        for i, rail in enumerate(rails)
    )
    return Scenario("model_loop", drones, actors, control_hz=CONTROL_HZ)


class ModelLoop:
    """Drones on the model, constant-velocity subjects, observations as the env builds them."""

    def __init__(self, scenario: Scenario, subject_positions: np.ndarray,
                 subject_velocities: np.ndarray, gimbal_pitch: float = 0.2) -> None:
        self.scenario = scenario
        self.n_drones, self.n_subjects = len(scenario.drones), len(scenario.actors)
        self.layout = ObservationLayout(self.n_subjects, self.n_drones)
        self.rails = [VirtualRail(np.array(d.shot.rail_points)) for d in scenario.drones]
        self.x = [
            hover_state(np.array(d.start_position), d.start_yaw_rad, gimbal_pitch)
            for d in scenario.drones
        ]
        self.vz = np.zeros(self.n_drones)
        self.theta = [rail.closest_theta(x[:3]) for rail, x in zip(self.rails, self.x, strict=True)]
        self.subjects = np.array(subject_positions, dtype=float)
        self.velocities = np.array(subject_velocities, dtype=float)
        self.targets = [targets_array(d.shot.framing, self.n_subjects) for d in scenario.drones]
        self.dt = 1.0 / scenario.control_hz

    def observations(self) -> dict[str, np.ndarray]:
        result = {}
        estimates = np.hstack([self.subjects, self.velocities])
        for i, x in enumerate(self.x):
            rail = self.rails[i]
            self.theta[i] = rail.closest_theta(x[:3], near=self.theta[i], window_m=2.0)
            view = DroneView(
                x[:3], np.array([x[3], x[4], self.vz[i]]), x[5:8], x[8:10], rail, self.theta[i],
                self.scenario.drones[i].shot.beta, self.targets[i],
            )
            others = np.array([self.x[j][:3] for j in range(self.n_drones) if j != i])
            result[f"drone_{i}"] = build_observation(
                self.layout, view, estimates, others.reshape(-1, 3), 10.0
            )
        return result

    def step(self, actions: dict[str, np.ndarray]) -> None:
        for i in range(self.n_drones):
            u = action_to_input(np.asarray(actions[f"drone_{i}"], dtype=float))
            self.vz[i] = u[0]
            self.x[i] = discrete_step(self.x[i], u, self.dt)
        self.subjects = self.subjects + self.dt * self.velocities

    def framing_error_px(self, drone: int, subject: int) -> float:
        x = self.x[drone]
        pixel, depth = project(camera_rotation(x), x[:3], self.subjects[subject], BEBOP2_INTRINSICS)
        assert depth > 0, "subject behind the camera"
        return float(np.linalg.norm(pixel - self.targets[drone][0:2, subject]))

    def contour_error_m(self, drone: int) -> float:
        return self.rails[drone].errors(self.x[drone][:3], self.theta[drone])[1]

    def min_subject_ellipsoid(self, drone: int) -> float:
        return min(
            ellipsoid_value(self.x[drone][:3], s, SUBJECT_ELLIPSOID) for s in self.subjects
        )

    def drone_ellipsoid(self, i: int, j: int) -> float:
        return ellipsoid_value(self.x[i][:3], self.x[j][:3], DRONE_ELLIPSOID)

    def others(self, drone: int) -> np.ndarray:
        """(OTHER_ROWS, M-1) the other drones' columns as the env's reward builds them."""
        columns = [np.array(other_row(self.x[j])).ravel()
                   for j in range(self.n_drones) if j != drone]
        return np.array(columns).reshape(-1, OTHER_ROWS).T

    def in_image(self, viewer: int, other: int) -> bool:
        """Any part of drone `other`'s bounding sphere in drone `viewer`'s image."""
        x = self.x[viewer]
        return float(sphere_in_image(
            ca.DM(camera_rotation(x)), ca.DM(x[:3]), ca.DM(self.x[other][:3]),
            BEBOP2_INTRINSICS, DEFAULT_PARAMS.bounding_radius_m,
        )) == 1.0

    def stage_cost(self, drone: int, action: np.ndarray, theta_dot: float = 0.0) -> float:
        """What the env rewards: the total of `stage_cost_terms` on the plant state."""
        x = self.x[drone]
        point, tangent = self.rails[drone].point(self.theta[drone]), self.rails[drone].tangent(
            self.theta[drone]
        )
        others = self.others(drone)
        return stage_cost_terms(
            x, np.asarray(action, dtype=float), theta_dot, self.subjects.T, self.targets[drone],
            point, tangent, others, DEFAULT_WEIGHTS.vector(),
            self.scenario.drones[drone].shot.beta, BEBOP2_INTRINSICS,
        )[-1]


STRAIGHT_RAIL = np.array([[0.0, -2.0, 2.0], [14.0, -2.0, 2.0]])
ONE_SUBJECT = (FramingTarget(0, (428.0, 240.0), 4.0),)


def walking_subject_loop() -> ModelLoop:
    scenario = make_scenario([STRAIGHT_RAIL], ONE_SUBJECT, n_subjects=1, beta=1.0)
    return ModelLoop(scenario, [[0.0, 2.0, 0.9]], [[0.8, 0.0, 0.0]])


def run(loop: ModelLoop, policy: MPCCPolicy, steps: int) -> list[dict[str, np.ndarray]]:
    actions = []
    for _ in range(steps):
        action = policy.act(loop.observations())
        loop.step(action)
        actions.append(action)
    return actions


def _as_sx(value: object) -> object:
    return ca.SX(value) if isinstance(value, np.ndarray | float) else value


def test_residual_form_equals_the_shared_stage_cost(rng: np.random.Generator) -> None:
    """||r||^2 + l of the Gauss-Newton residuals is the env's stage cost, term for term."""
    rail = VirtualRail(np.array([[0.0, 0.0, 2.0], [3.0, 1.0, 2.5], [6.0, 0.0, 2.0]]))
    point, tangent = local_rail(rail.local_parameters(2.0), 2.3)
    x = hover_state(np.array([1.0, -1.0, 2.2]), yaw=0.4, gimbal_pitch=0.3)
    x[3:7] = rng.normal(scale=0.3, size=4)
    subjects = np.array([[4.0, 1.0, 0.9], [3.0, 3.0, 1.0]]).T
    targets = np.array([[300.0, 200.0, 4.0, 1.0, 0.5], [500.0, 260.0, 3.0, 0.7, 1.0]]).T
    # The second other drone sits on the optical axis, in the image and inside the view cone,
    # looking back at this drone (both sides of the cooperative term are exercised).
    ahead = x[:3] + 3.0 * camera_rotation(x)[2, :]
    others = np.array([[3.0, -0.5, 2.1, 0.2, 0.1, 1.0, 1.0],
                       [*ahead, 0.4 + math.pi, 0.0, 0.7, 1.6]]).T  # the last zooms 1.6 times
    for weights in (DEFAULT_WEIGHTS, DEFAULT_WEIGHTS.with_visibility("paper"),
                    DEFAULT_WEIGHTS.replace(visibility_paper=0.3)):
        args = (x, rng.uniform(-1, 1, 6), 0.7, subjects, targets, point, tangent, others,
                weights.vector(), 1.5, BEBOP2_INTRINSICS, DEFAULT_PARAMS)
        terms = stage_cost_terms(*args)
        assert terms[3] > 0, "the visibility term must be exercised"
        residuals, linear = stage_residuals(*[_as_sx(a) for a in args])
        value = float(ca.evalf(ca.sumsqr(residuals) + linear))
        assert value == pytest.approx(terms[-1], rel=1e-10)


@pytest.mark.parametrize("zoom", [None, ZoomSpec(rate_per_s=0.8)], ids=["fixed", "zooming"])
def test_solver_objective_is_the_sum_of_shared_stage_costs(
    rng: np.random.Generator, zoom: ZoomSpec | None,
) -> None:
    """f(w, p) = sum_k stage_cost_terms + slack penalty + a_N J_N, evaluated independently; a
    zooming drone's stages at the intrinsics of its planned zoom z_f,k, with the action
    [a, a_z]."""
    config = ProblemConfig(n_subjects=2, n_others=1, horizon=4, dt_s=0.1, zoom=zoom)
    problem = MPCCProblem(config)
    rail_params = VirtualRail(STRAIGHT_RAIL).local_parameters(1.0)
    subjects = np.array([[2.0, 2.0, 0.9, 0.5, 0.1, 0.0], [3.0, 2.5, 0.9, -0.2, 0.3, 0.0]])
    targets = np.array([[300.0, 200.0, 4.0, 1.0, 0.5], [500.0, 260.0, 3.0, 0.7, 1.0]])
    others = rng.normal(size=(config.horizon + 1, 1, 3)) + np.array([1.0, -3.0, 2.0])
    views = np.stack([rng.uniform(-3, 3, (config.horizon + 1, 1)),
                      rng.uniform(0, 0.5, (config.horizon + 1, 1)),
                      np.full((config.horizon + 1, 1), 0.8),
                      rng.uniform(1.0, 2.0, (config.horizon + 1, 1))], axis=2)
    weights, beta = DEFAULT_WEIGHTS.vector(), 0.8
    w = rng.normal(scale=0.2, size=problem.n_w)
    w[problem.state_index[:, 0:3]] += np.array([1.0, -2.0, 2.0])
    w[problem.state_index[:, THETA]] = np.linspace(1.0, 1.5, config.horizon + 1)
    if zoom is not None:
        w[problem.state_index[:, ZOOM]] = np.linspace(1.2, 2.0, config.horizon + 1)
    slack_index = problem.input_index[:, config.n_controls:]
    w[slack_index] = np.abs(w[slack_index])
    p = problem.layout.pack(w[problem.state_index[0, :10]], 1.0, subjects, rail_params, targets,
                            weights, beta, others, views, zoom0=1.2)
    solver_cost = float(ca.Function("f", [problem.w, problem.p], [problem.f])(w, p))
    columns = config.action_columns()
    expected = 0.0
    for k in range(config.horizon + 1):
        z = w[problem.state_index[k]]
        predicted = (subjects[:, 0:3] + k * config.dt_s * subjects[:, 3:6]).T
        point, tangent = local_rail(rail_params, z[THETA])
        if k < config.horizon:
            v = w[problem.input_index[k]]
            action, theta_dot, scale = v[columns], v[THETA_DOT], 1.0
            slacks = v[config.n_controls:]
            expected += DEFAULT_WEIGHTS.slack_l1 * slacks.sum()
            expected += DEFAULT_WEIGHTS.slack_l2 * (slacks**2).sum()
        else:
            action, theta_dot, scale = np.zeros(len(columns)), 0.0, DEFAULT_WEIGHTS.terminal
        camera = BEBOP2_INTRINSICS if zoom is None else BEBOP2_INTRINSICS.at_zoom(float(z[ZOOM]))
        expected += scale * stage_cost_terms(
            z[:10], action, theta_dot, predicted, targets.T, point, tangent,
            np.hstack([others[k], views[k]]).T, weights, beta, camera, DEFAULT_PARAMS,
        )[-1]
    assert solver_cost == pytest.approx(expected, rel=1e-10)


def test_the_planning_spread_adds_the_hand_computed_occlusion_cost() -> None:
    """One occluder slot: a 0.3 m pillar 1 m beside the sight line from a camera held at
    (0, -4, 2) to a standing subject at (0, 4, 2), a quarter of the way along (d = 0.7 m at
    fraction 0.25). Without a spread the sight line is clear of the 0.2 m margin at every
    stage; spreads (0, 2.4, 3.2) m add depths 0, 0.2 + 0.6 - 0.7 = 0.1 and 0.2 + 0.8 - 0.7 =
    0.3 m, so the objective grows by Q_o (0.1^2 + a_N 0.3^2) = 10 (0.01 + 5 0.09) = 4.6."""
    config = ProblemConfig(n_subjects=1, n_others=0, horizon=2, dt_s=0.5, n_occluders=1)
    problem = MPCCProblem(config)
    w = np.zeros(problem.n_w)
    w[problem.state_index[:, 0:3]] = [0.0, -4.0, 2.0]
    w[problem.state_index[:, THETA]] = 1.0
    pillar = np.array([[1.0, -2.0, 2.0, 0.3, 0.3, 2.0, 1.0, 0.0, 0.3]])
    weights = DEFAULT_WEIGHTS.vector()
    assert DEFAULT_WEIGHTS.occlusion_per_m2 == 10.0 and DEFAULT_WEIGHTS.terminal == 5.0

    def cost(spread: np.ndarray | None) -> float:
        p = problem.layout.pack(
            w[problem.state_index[0, :10]], 1.0, np.array([[0.0, 4.0, 2.0, 0, 0, 0]]),
            VirtualRail(STRAIGHT_RAIL).local_parameters(1.0),
            np.array([[428.0, 240.0, 8.0, 1.0, 1.0]]), weights, 0.5, np.zeros((3, 0, 3)),
            occluders=pillar, sight=np.full((3, 1, 1), 0.25), spread=spread,
        )
        return float(ca.Function("f", [problem.w, problem.p], [problem.f])(w, p))

    assert cost(np.array([0.0, 2.4, 3.2])) - cost(None) == pytest.approx(4.6, rel=1e-6)


@pytest.mark.parametrize("solver", ["rti", "fatrop"])
def test_tracks_the_rail_and_frames_a_walking_subject(solver: str) -> None:
    loop = walking_subject_loop()
    policy = lockstep_mpcc(loop.scenario, solver=solver)
    framing, contour, clearance = [], [], []
    for step in range(120):
        loop.step(policy.act(loop.observations()))
        clearance.append(loop.min_subject_ellipsoid(0))
        if step >= 45:
            framing.append(loop.framing_error_px(0, 0))
            contour.append(loop.contour_error_m(0))
    assert policy.fallback_counts["drone_0"]["none"] == 120
    assert np.median(framing) < 25.0
    assert max(framing) < 60.0
    assert max(contour) < 0.3
    assert min(clearance) > 1.0
    assert loop.x[0][0] > 2.0, "beta > 0 and a subject walking along +x: the drone advances"


def crossing_rails_loop() -> ModelLoop:
    """Two drones on rails that cross at the origin, both framing a subject standing at
    (0, 5, 0.9) and advancing (beta = 3)."""
    rails = [np.array([[-4.0, -4.0, 2.0], [4.0, 4.0, 2.0]]),
             np.array([[4.0, -4.0, 2.0], [-4.0, 4.0, 2.0]])]
    framing = (FramingTarget(0, (428.0, 240.0), 5.0),)
    scenario = make_scenario(rails, framing, n_subjects=1, beta=3.0, yaw=math.pi / 2)
    return ModelLoop(scenario, [[0.0, 5.0, 0.9]], [[0.0, 0.0, 0.0]])


def test_two_drones_on_crossing_rails_keep_their_separation() -> None:
    """The collision constraints alone (no visibility cost): past the crossing the drones face
    each other across the subject, a view conflict by geometry this test is not about."""
    loop = crossing_rails_loop()
    policy = lockstep_mpcc(loop.scenario, solver="rti",
                           weights=DEFAULT_WEIGHTS.without_visibility())
    separation = []
    for _ in range(150):
        loop.step(policy.act(loop.observations()))
        separation.append(loop.drone_ellipsoid(0, 1))
    assert min(separation) > 0.98
    assert loop.theta[0] > 6.0 and loop.theta[1] > 6.0, "both drones pass the crossing"


def test_priority_planning_leaves_avoidance_to_the_lower_priority_drone() -> None:
    """Paper Fig. 4: drone 0 does not avoid drone 1, drone 1 avoids drone 0's published plan;
    both keep every cost term (drone 0 still pays for drone 1 in its image)."""
    loop = crossing_rails_loop()
    policy = lockstep_mpcc(loop.scenario, solver="rti", cooperation="priority")
    assert [s.problem.config.n_others for s in policy._solvers] == [1, 1]
    assert [s.problem.config.n_avoided_others for s in policy._solvers] == [0, 1]
    separation, contour = [], []
    for _ in range(150):
        loop.step(policy.act(loop.observations()))
        separation.append(loop.drone_ellipsoid(0, 1))
        contour.append([loop.contour_error_m(0), loop.contour_error_m(1)])
    assert min(separation) > 0.98
    assert loop.theta[0] > 6.0 and loop.theta[1] > 6.0, "both drones pass the crossing"
    deviation = np.max(contour, axis=0)
    assert deviation[1] > deviation[0], "the drone that yields leaves its rail further"


def test_an_injected_solver_failure_falls_back_without_an_exception() -> None:
    loop = walking_subject_loop()
    policy = lockstep_mpcc(loop.scenario, solver="rti", alarm_after=3)
    run(loop, policy, 10)
    policy.inject_failure("drone_0")
    loop.step(policy.act(loop.observations()))
    stats = policy.last_stats["drone_0"]
    assert stats.fallback == "shifted" and not stats.alarm
    n_failures = policy.max_shifted_steps + 3
    policy.inject_failure("drone_0", steps=n_failures)
    fallbacks = []
    for _ in range(n_failures):
        action = policy.act(loop.observations())
        assert np.all(np.abs(action["drone_0"]) <= 1.0) and action["drone_0"].dtype == np.float32
        loop.step(action)
        fallbacks.append(policy.last_stats["drone_0"].fallback)
    assert set(fallbacks) == {"shifted", "hover"}, "the shifted plan runs out, then hover"
    assert fallbacks[-1] == "hover" and policy.last_stats["drone_0"].alarm
    run(loop, policy, 3)
    assert policy.last_stats["drone_0"].fallback == "none"
    counts = policy.fallback_counts["drone_0"]
    assert counts["shifted"] + counts["hover"] == n_failures + 1


def test_an_rti_solve_depends_only_on_its_inputs() -> None:
    """The RTI's buffers carry nothing from one solve to the next: a solve repeated after
    twenty others, and the same solve by a freshly built solver, agree exactly."""
    loop = walking_subject_loop()
    policy = lockstep_mpcc(loop.scenario, solver="rti")
    solver = policy._solvers[0]
    calls = []
    original = solver.solve
    solver.solve = lambda *args: calls.append(args) or original(*args)  # type: ignore[method-assign]
    run(loop, policy, 20)
    first = original(*calls[5])
    assert first.success
    again = original(*calls[5])
    fresh = RTISolver(MPCCProblem(solver.problem.config, gap_sign=-1.0)).solve(*calls[5])
    for result in (again, fresh):
        np.testing.assert_array_equal(result.w, first.w)
        np.testing.assert_array_equal(result.lam_g, first.lam_g)


def test_a_live_rail_change_takes_effect_without_a_rebuild() -> None:
    """The drone (framing a subject 4 m away) moves to a rail 1 m further and 0.5 m higher;
    the distance term pulls it back by about 1/6 m (10 c^2 + 2 (1 - c)^2 is least there)."""
    loop = walking_subject_loop()
    policy = lockstep_mpcc(loop.scenario, solver="rti")
    run(loop, policy, 30)
    builds = policy.solver_builds
    old_rail = loop.rails[0]
    loop.rails[0] = old_rail.translated(np.array([0.0, -1.0, 0.5]))
    loop.theta[0] = loop.rails[0].closest_theta(loop.x[0][:3])
    run(loop, policy, 60)
    assert policy.solver_builds == builds
    assert loop.contour_error_m(0) < 0.3
    old_contour = old_rail.errors(loop.x[0][:3], old_rail.closest_theta(loop.x[0][:3]))[1]
    assert old_contour > 0.8


def test_rti_and_full_nlp_solvers_reach_similar_closed_loop_costs() -> None:
    costs = {}
    for solver in ("rti", "ipopt"):
        loop = walking_subject_loop()
        policy = lockstep_mpcc(loop.scenario, solver=solver)
        total = 0.0
        for _ in range(60):
            action = policy.act(loop.observations())
            loop.step(action)
            total += loop.stage_cost(0, action["drone_0"])
        costs[solver] = total
    assert costs["rti"] == pytest.approx(costs["ipopt"], rel=0.05)


def test_bench_mpcc_prints_only_json_on_stdout_and_writes_its_plot(
    capfd: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from scenarios.cli import main

    plot = tmp_path / "timings.png"
    code = main(["bench-mpcc", "--json", "--steps", "10", "--drones", "1,2",
                 "--solvers", "rti", "--plot", str(plot), "--no-progress"])
    assert code == 0
    report = json.loads(capfd.readouterr().out)
    rows = report["results"]
    runs = [(r["drones"], r["solver"], r["steps"]) for r in rows]
    assert runs == [(1, "rti", 10), (2, "rti", 10)]
    for row in rows:
        assert 0 < row["solve_ms_median"] <= row["solve_ms_p95"] <= row["solve_ms_max"]
        assert row["solve_cpu_ms_median"] > 0 and row["step_cpu_ms_median"] > 0
        assert sum(row["fallback_reasons"].values()) == row["fallbacks"]
        assert row["collisions"] == 0 and row["cooperation"] == "sequential"
    assert plot.stat().st_size > 10_000


def test_bench_mpcc_runs_the_nlp_reference_only_up_to_its_drone_limit() -> None:
    from scenarios.bench_mpcc_runs import benchmark_runs, benchmark_scenario

    assert benchmark_runs((1, 4, 6), ("rti", "ipopt"), 4) == [
        (1, "rti"), (1, "ipopt"), (4, "rti"), (4, "ipopt"), (6, "rti")]
    assert [len(benchmark_scenario(d).drones) for d in (1, 4, 5, 6, 8)] == [1, 4, 5, 6, 8]
    assert benchmark_scenario(6).name == "six_drones"
    with pytest.raises(ValueError, match="drones"):
        benchmark_scenario(9)


def test_a_subject_driven_rail_follows_the_walker_without_progress_reward() -> None:
    """beta = 0: nothing rewards rail progress, so the drone advances along its rail only as
    far as framing the walker (0.8 m/s along +x) demands, and keeps pace with it."""
    scenario = make_scenario([STRAIGHT_RAIL], ONE_SUBJECT, n_subjects=1, beta=0.0)
    loop = ModelLoop(scenario, [[2.0, 2.0, 0.9]], [[0.8, 0.0, 0.0]])
    policy = lockstep_mpcc(loop.scenario, solver="rti")
    framing = []
    for step in range(150):
        loop.step(policy.act(loop.observations()))
        if step >= 60:
            framing.append(loop.framing_error_px(0, 0))
    walked = 0.8 * 150 / CONTROL_HZ
    assert np.median(framing) < 15.0
    assert abs(loop.x[0][0] - (2.0 + walked)) < 1.5, "level with the walker, 4 m away"
    assert policy.fallback_counts["drone_0"]["none"] == 150


def test_one_drone_frames_two_subjects_on_their_pixels() -> None:
    """Targets taken from a pose on the rail (so both can be met at once); the drone starts
    1.5 m along the rail and 0.3 rad off that yaw and must bring both subjects to them."""
    subjects = np.array([[3.0, 2.5, 0.9], [5.0, 1.0, 0.9]])
    pose = hover_state(np.array([4.0, -2.0, 2.0]), yaw=1.45, gimbal_pitch=0.2)
    rotation = camera_rotation(pose)
    pixels = [project(rotation, pose[:3], s, BEBOP2_INTRINSICS)[0] for s in subjects]
    distances = [float(np.linalg.norm(s - pose[:3])) for s in subjects]
    framing = tuple(FramingTarget(k, tuple(map(float, pixels[k])), distances[k])
                    for k in range(2))
    scenario = make_scenario([STRAIGHT_RAIL], framing, n_subjects=2, beta=0.0, yaw=1.15)
    scenario = dataclasses.replace(scenario, drones=(dataclasses.replace(
        scenario.drones[0], start_position=(2.5, -2.0, 2.0)),))
    loop = ModelLoop(scenario, subjects, np.zeros((2, 3)))
    policy = lockstep_mpcc(loop.scenario, solver="rti")
    run(loop, policy, 120)
    assert loop.framing_error_px(0, 0) < 12.0 and loop.framing_error_px(0, 1) < 12.0
    assert abs(loop.x[0][0] - 4.0) < 0.8, "back at the pose the targets came from"


def fig6_loop() -> ModelLoop:
    """Paper Fig. 6 on the model: a close-up drone 3 m from a standing subject (1 m to its
    side), inside the image of a wide drone 6.5 m away on the same side, on a rail long enough
    to step aside (its framing distance weighted lightly)."""
    close_up = (FramingTarget(0, (428.0, 240.0), 3.0, 1.0, 0.1),)
    wide = (FramingTarget(0, (428.0, 240.0), 6.5),)
    rails = [np.array([[-6.0, -3.0, 1.8], [6.0, -3.0, 1.8]]),
             np.array([[-2.0, -6.5, 2.4], [2.0, -6.5, 2.4]])]
    drones = tuple(
        DroneSpec(f"drone_{i}", start, Shot(tuple(map(tuple, rail)), framing, 0.0),
                  start_yaw_rad=math.pi / 2)
        for i, (rail, framing, start) in enumerate(
            zip(rails, (close_up, wide), ((1.0, -3.0, 1.8), (0.0, -6.5, 2.4)), strict=True)
        )
    )
    actors = (ActorSpec("subject", WaypointMotion(((0.0, 0.0, 0.9),))),)
    scenario = Scenario("fig6", drones, actors, control_hz=CONTROL_HZ)
    return ModelLoop(scenario, [[0.0, 0.0, 0.9]], [[0.0, 0.0, 0.0]], gimbal_pitch=0.25)


def test_fig6_visibility_planning_clears_the_wide_shot() -> None:
    """Without the visibility cost the close-up drone stays in the wide drone's image; with
    it, the close-up drone steps aside and the wide drone keeps its framing."""
    seen = {}
    for name, weights in (("novis", DEFAULT_WEIGHTS.without_visibility()),
                          ("mpcc", DEFAULT_WEIGHTS)):
        loop = fig6_loop()
        policy = lockstep_mpcc(loop.scenario, solver="rti", weights=weights)
        in_view, framing = [], []
        for step in range(150):
            loop.step(policy.act(loop.observations()))
            if step >= 90:
                in_view.append(loop.in_image(1, 0))
                framing.append(loop.framing_error_px(1, 0))
        seen[name] = (np.mean(in_view), np.median(framing), loop.x[0][0])
    assert seen["novis"][0] == 1.0, seen
    assert seen["mpcc"][0] == 0.0 and seen["mpcc"][1] < 15.0, seen


def test_a_live_weights_edit_plans_as_a_policy_built_with_those_weights() -> None:
    """`policy.weights = w` (the Director's live edit) reaches every drone's problem: the next
    actions equal those of a policy constructed with `w`, and differ from the old weights'."""
    scenario = load("two_drone_visibility")
    heavier = DEFAULT_WEIGHTS.replace(image_x=400.0, image_y=400.0)
    env = CinemaParallelEnv(scenario)
    observations, _ = env.reset(seed=0)
    env.close()
    edited, built, unchanged = MPCCPolicy(scenario), MPCCPolicy(scenario, weights=heavier), \
        MPCCPolicy(scenario)
    edited.weights = heavier
    actions = [policy.act(observations) for policy in (edited, built, unchanged)]
    for agent in observations:
        np.testing.assert_array_equal(actions[0][agent], actions[1][agent])
    assert any(not np.array_equal(actions[0][a], actions[2][a]) for a in observations)
