"""The benchmark suite: episodes run, metrics have known answers, executors agree, reports."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cinema_env.camera import BEBOP2_INTRINSICS as K
from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import (
    ActorSpec,
    DroneSpec,
    FramingTarget,
    Scenario,
    Shot,
    WaypointMotion,
)
from cinema_env.shotfile import names
from scenarios.metrics import TIMING_METRICS, EpisodeRecorder
from scenarios.policies import make_policy
from scenarios.report import (
    markdown_table,
    mean_interval,
    per_seed_table,
    worst_drone_table,
    write_report,
)
from scenarios.suite import EpisodeSpec, episode_specs, run_episode, run_suite

CONE_STUDY = str(
    Path(__file__).resolve().parents[1] / "scenarios" / "studies" / "two_drone_visibility_cone.yaml"
)


@pytest.mark.parametrize("name", names())
def test_every_library_scenario_runs_a_few_steps(name: str) -> None:
    record = run_episode(EpisodeSpec(name, "hover", 0, max_steps=5))
    assert record["team"]["steps"] == 5
    assert len(record["drones"]) == len(record["rails"])


def still_scenario(target_pixel: tuple[float, float], rail_offset_m: float) -> Scenario:
    """A drone hovering at (0, 0, 0.9) looking +x at a subject standing at (5, -1, 0.9)."""
    rail = ((-3.0, rail_offset_m, 0.9), (3.0, rail_offset_m, 0.9))
    drone = DroneSpec("cam", (0.0, 0.0, 0.9),
                      Shot(rail, (FramingTarget(0, target_pixel, 5.0),), 0.0))
    actor = ActorSpec("stand", WaypointMotion(((5.0, -1.0, 0.9),)))
    return Scenario("still", (drone,), (actor,), duration_s=1.0)


def test_known_offset_gives_the_exact_pixel_and_contour_error() -> None:
    # The subject is 1 m right of the optical axis at 5 m depth: u = cx + fx / 5, v = cy.
    expected_u = K.cx + K.fx / 5.0
    target = (expected_u - 30.0, K.cy + 40.0)
    env = CinemaParallelEnv(still_scenario(target, rail_offset_m=1.0))
    env.reset(seed=0)
    policy = make_policy("hover", env.scenario)
    observations, _ = env.reset(seed=0)
    recorder = EpisodeRecorder(env.possible_agents, env.control_dt_s)
    while env.agents:
        actions = policy.act(observations)
        observations, rewards, _, _, infos = env.step(actions)
        recorder.record(actions, rewards, infos, 0.0, 0.0)
    summary = recorder.summary()["drone_0"]
    assert summary["framing_error_px_median"] == pytest.approx(50.0, abs=0.5)
    assert summary["contour_error_m_rms"] == pytest.approx(1.0, abs=0.01)
    assert summary["min_actor_separation_m"] == pytest.approx(math.hypot(5.0, 1.0), abs=0.01)
    assert summary["in_frame_fraction"] == 1.0 and summary["collisions"] == 0


def synthetic_info(error: float, contour: float, position: list[float]) -> dict:
    return {
        "progress_m": 1.0,
        "metrics": {
            "framed": np.array([True]),
            "framing_error_px": np.array([error]), "in_frame": np.array([error < 100]),
            "distance_error_m": np.array([0.0]), "subject_distances_m": np.array([4.0]),
            "contour_error_m": contour, "lag_error_m": 0.0,
            "rail_length_m": 10.0, "drones_in_view": [],
        },
        "true_state": np.array([*position, 0, 0, 0, 0, 0, 0, 0]),
        "true_velocity": np.zeros(3), "collisions": (),
    }


def test_recorder_reduces_known_series_exactly() -> None:
    errors = [10.0, 20.0, 30.0, 200.0]
    contours = [3.0, 4.0, 0.0, 0.0]
    recorder = EpisodeRecorder(["drone_0", "drone_1"], 0.1)
    for k, (e, c) in enumerate(zip(errors, contours, strict=True)):
        infos = {"drone_0": synthetic_info(e, c, [0.0, 0.0, 1.0]),
                 "drone_1": synthetic_info(0.0, 0.0, [3.0, 3.0 - k, 1.0])}
        actions = {"drone_0": np.full(6, 0.5), "drone_1": np.zeros(6)}
        recorder.record(actions, {"drone_0": -1.0, "drone_1": 0.0}, infos, 0.002, 0.001)
    summary = recorder.summary()
    d0 = summary["drone_0"]
    assert d0["framing_error_px_median"] == pytest.approx(25.0)
    assert d0["framing_error_px_p95"] == pytest.approx(np.percentile(errors, 95))
    assert d0["in_frame_fraction"] == pytest.approx(0.75)
    assert d0["contour_error_m_rms"] == pytest.approx(math.sqrt((9 + 16) / 4))
    assert d0["contour_error_m_max"] == 4.0
    assert d0["min_drone_separation_m"] == pytest.approx(3.0)
    assert d0["control_effort"] == pytest.approx(6 * 0.25)
    assert d0["return"] == -4.0
    assert d0["act_ms_median"] == pytest.approx(2.0)
    assert d0["real_time_factor"] == pytest.approx(0.4 / 0.012)


def test_mean_interval_is_student_t() -> None:
    mean, half = mean_interval([1.0, 2.0, 3.0])
    assert mean == 2.0
    assert half == pytest.approx(4.302653 * 1.0 / math.sqrt(3), rel=1e-5)
    assert mean_interval([5.0]) == (5.0, 0.0)


def test_unknown_policy_is_named() -> None:
    with pytest.raises(ValueError, match="'mpc'"):
        make_policy("mpc", still_scenario((0.0, 0.0), 0.0))


def test_the_solve_budget_reaches_every_mpcc_policy_and_only_them() -> None:
    """`solve_budget_s` (cinema bench --solve-budget-ms) sets the MPCC policies' budget; None
    keeps their default, the control period (1/30 s here) less 20 %; others accept it."""
    scenario = still_scenario((0.0, 0.0), 0.0)
    for name in ("mpcc", "mpcc-novis", "mpcc-priority"):
        assert make_policy(name, scenario, solve_budget_s=math.inf).solve_budget_s == math.inf
        assert make_policy(name, scenario, solve_budget_s=0.05).solve_budget_s == 0.05
        default = make_policy(name, scenario).solve_budget_s
        assert default == pytest.approx(0.8 / scenario.control_hz)
    make_policy("hover", scenario, solve_budget_s=math.inf)


def _deterministic(record: dict) -> dict:
    return {
        agent: {k: v for k, v in metrics.items() if k not in TIMING_METRICS}
        for agent, metrics in record["drones"].items()
    }


def test_local_and_ray_executors_give_identical_results(tmp_path) -> None:
    specs = episode_specs(["dolly", "crossing_rails"], ["heuristic"], range(2), max_steps=40)
    local = run_suite(specs, "local", workers=2, progress=False)
    ray_records = run_suite(specs, "ray", workers=2, progress=False)
    assert [(r["scenario"], r["seed"]) for r in local] == [
        (r["scenario"], r["seed"]) for r in ray_records
    ]
    for a, b in zip(local, ray_records, strict=True):
        assert json.dumps(_deterministic(a)) == json.dumps(_deterministic(b))
        assert a["trajectories"] == b["trajectories"]
    write_report(local, tmp_path, {"test": True})
    table = (tmp_path / "results.md").read_text()
    assert "| dolly | heuristic | 2 |" in table and "| crossing_rails | heuristic | 2 |" in table
    assert (tmp_path / "metrics.png").stat().st_size > 10_000
    assert (tmp_path / "top_views.png").stat().st_size > 10_000
    payload = json.loads((tmp_path / "results.json").read_text())
    assert len(payload["records"]) == 4 and payload["versions"]["casadi"].startswith("3.8")
    assert markdown_table(local).count("\n") == 4


def test_mutual_visibility_from_segmentation_masks_matches_geometry_when_in_plain_view() -> None:
    """The cone study starts with the close-up drone in the middle of the wide drone's image:
    the rendered mask sees it, as the geometric test does."""
    geometric = run_episode(EpisodeSpec(CONE_STUDY, "hover", 0, max_steps=3))
    masked = run_episode(EpisodeSpec(CONE_STUDY, "hover", 0, max_steps=3, masks=True))
    for record in (geometric, masked):
        assert record["drones"]["drone_1"]["other_drone_in_image_fraction"] == 1.0
        assert record["drones"]["drone_0"]["other_drone_in_image_fraction"] == 0.0


def test_bench_cli_names_a_bad_scenario_or_policy_before_running(tmp_path, capsys) -> None:
    from scenarios.cli import main

    assert main(["bench", "--scenarios", "nope", "--out", str(tmp_path)]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["bench", "--scenarios", "dolly", "--policies", "mpc", "--out", str(tmp_path)]) == 2
    assert "unknown policy 'mpc'" in capsys.readouterr().err


def test_unoccluded_fraction_counts_steps_with_a_clear_sight_line() -> None:
    recorder = EpisodeRecorder(["drone_0"], 0.1)
    for occluded in (False, True, False, False):
        info = synthetic_info(5.0, 0.0, [0.0, 0.0, 1.0])
        info["metrics"]["subject_occluded"] = np.array([occluded])
        recorder.record({"drone_0": np.zeros(6)}, {"drone_0": 0.0}, {"drone_0": info}, 0.0, 0.0)
    summary = recorder.summary()["drone_0"]
    assert summary["subject_unoccluded_fraction"] == 0.75
    assert summary["subject_unoccluded_fraction_s0"] == 0.75


def test_unoccluded_fraction_from_masks_matches_geometry_in_plain_view() -> None:
    geometric = run_episode(EpisodeSpec("pillar_gallery", "hover", 0, max_steps=3))
    masked = run_episode(EpisodeSpec("pillar_gallery", "hover", 0, max_steps=3, masks=True))
    for agent in ("drone_0", "drone_1"):
        assert geometric["drones"][agent]["subject_unoccluded_fraction"] == 1.0
        assert masked["drones"][agent]["subject_unoccluded_fraction"] == 1.0


def test_keep_out_metrics_time_the_first_step_outside_every_ellipsoid() -> None:
    recorder = EpisodeRecorder(["drone_0", "drone_1"], 0.1)
    gaps = [0.45, 0.6, 0.95, 1.2]  # horizontal gaps (m); the drone ellipsoid's axis is 0.9 m
    for gap in gaps:
        infos = {"drone_0": synthetic_info(0.0, 0.0, [0.0, 0.0, 2.0]),
                 "drone_1": synthetic_info(0.0, 0.0, [gap, 0.0, 2.0])}
        recorder.record({a: np.zeros(6) for a in infos}, dict.fromkeys(infos, 0.0), infos,
                        0.0, 0.0)
    summary = recorder.summary()["drone_1"]
    assert summary["min_drone_ellipsoid_value"] == pytest.approx((0.45 / 0.9) ** 2)
    assert summary["keep_out_clear_time_s"] == pytest.approx(0.3)


def test_a_drone_just_outside_the_image_edge_counts_while_its_sphere_reaches_in() -> None:
    """Drone 1 stands beyond the right image edge of drone 0 (looking +x): with its centre
    0.1 m past the edge plane it still counts (bounding sphere 0.25 m), 0.6 m past it does
    not; the point projection alone would count neither."""
    half = math.atan((K.width_px - K.cx) / K.fx)
    fractions = []
    for beyond_m in (0.1, 0.6):
        depth = 6.0
        lateral = depth * math.tan(half) + beyond_m / math.cos(half)
        drones = (
            DroneSpec("cam", (0.0, 0.0, 2.0), Shot(((-3.0, 0.0, 2.0), (3.0, 0.0, 2.0)), (), 0.0)),
            DroneSpec("other", (depth, -lateral, 2.0),
                      Shot(((depth, -lateral - 3, 2.0), (depth, -lateral + 3, 2.0)), (), 0.0)),
        )
        actor = ActorSpec("stand", WaypointMotion(((-5.0, 5.0, 0.9),)))
        scenario = Scenario("edge", drones, (actor,), duration_s=0.2)
        env = CinemaParallelEnv(scenario)
        observations, _ = env.reset(seed=0)
        policy = make_policy("hover", scenario)
        recorder = EpisodeRecorder(env.possible_agents, env.control_dt_s)
        for _ in range(3):
            actions = policy.act(observations)
            observations, rewards, _, _, infos = env.step(actions)
            recorder.record(actions, rewards, infos, 0.0, 0.0)
        env.close()
        fractions.append(recorder.summary()["drone_0"]["other_drone_in_image_fraction"])
    assert fractions == [1.0, 0.0]


def test_worst_drone_table_names_the_worst_drone_and_early_ends() -> None:
    def record(seed: int, a: float, b: float, terminated: float) -> dict:
        drones = {
            "drone_0": {"framing_error_px_median": a, "in_frame_fraction": 1.0,
                        "other_drone_in_image_fraction": 0.0, "steps": 100.0},
            "drone_1": {"framing_error_px_median": b, "in_frame_fraction": 0.5,
                        "other_drone_in_image_fraction": 0.25, "steps": 100.0},
        }
        return {"scenario": "s", "policy": "p", "seed": seed, "drones": drones,
                "team": {"steps": 100.0 - 50 * terminated, "terminated": terminated}}

    table = worst_drone_table([record(0, 4.0, 2.0, 0.0), record(1, 6.0, 2.0, 1.0)])
    row = table.strip().splitlines()[-1]
    assert row == ("| s | p | 5.0 (drone_0) | 50.0 (drone_1) | 25.0 (drone_1) | 75 | 1 of 2 |")
    # every drone seed by seed, in seed order whatever the records' order; missing: a dash
    rows = per_seed_table([record(1, 6.0, 2.0, 1.0), record(0, 4.0, 2.0, 0.0)]).splitlines()
    assert rows[2] == ("| s | p | drone_0 | 4.0, 6.0 | 100, 100 | 0.0, 0.0 | –, – | –, – | –, – "
                       "| –, – | 1 |")
    assert rows[3].startswith("| s | p | drone_1 | 2.0, 2.0 | 50, 50 | 25.0, 25.0 |")
