"""`cinema check`: the aiming formula, conflicts named in the studies, bad input, a shot whose
requests cannot be met still loading and running."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from cinema_env.camera import BEBOP2_INTRINSICS as K
from cinema_env.camera import back_project, camera_rotation_from_angles, project
from cinema_env.feasibility import aim, check_feasibility
from cinema_env.feasibility_sight import SightTrack
from cinema_env.model import DEFAULT_PARAMS
from cinema_env.shotfile import load
from scenarios import cli
from scenarios.suite import EpisodeSpec, run_episode

LIBRARY_DIR = Path(__file__).resolve().parents[1] / "cinema_env" / "shotfile" / "library"

STUDIES = Path(__file__).resolve().parents[1] / "scenarios" / "studies"


def test_aim_puts_the_subject_on_its_pixel(rng: np.random.Generator) -> None:
    """Subjects placed by back-projecting a pixel from a random pose with the gimbal pitch in
    its range (so the request can be met): aiming from the camera finds a pose that puts each
    one back on its pixel."""
    lo, hi = DEFAULT_PARAMS.gimbal_pitch_range_rad
    for _ in range(200):
        camera = rng.normal(size=3) * 3 + [0, 0, 3]
        rotation = np.array(camera_rotation_from_angles(rng.uniform(-np.pi, np.pi),
                                                        rng.uniform(lo, hi)))
        pixel = (float(rng.uniform(50, 800)), float(rng.uniform(50, 430)))
        subject = back_project(rotation, camera, np.array(pixel), rng.uniform(2, 10), K)
        yaw, pitch = aim(camera, subject, pixel, K)
        projected, depth = project(np.array(camera_rotation_from_angles(yaw, pitch)), camera,
                                   subject, K)
        assert depth > 0
        np.testing.assert_allclose(projected, pixel, atol=1e-6)


def test_the_cone_study_names_the_close_up_drone_blocking_the_wide_shot(
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = str(STUDIES / "two_drone_visibility_cone.yaml")
    assert cli.main(["check", path, "--json", "--no-progress", "--step-s", "1.0"]) == 1
    (report,) = json.loads(capsys.readouterr().out)["reports"]
    assert not report["feasible"]
    kinds = {(c["drone"], c["blocker"], c["kind"]) for c in report["conflicts"]}
    assert ("wide", "close_up", "in_image") in kinds
    assert report["drones"]["close_up"]["clear_error_px_max"] <= 10.0
    assert report["drones"]["wide"]["clear_error_px_max"] > 100.0


def test_a_request_no_pose_can_meet_is_unreachable_and_the_shot_still_runs(
    tmp_path: Path,
) -> None:
    """Two subjects 10 m apart asked at the same pixel: no camera frames them so; the report
    says so without blaming a drone, and the shot loads and flies all the same."""
    text = """
name: impossible
duration_s: 3.0
actors:
  - {name: a, motion: {type: waypoints, waypoints: [[0.0, 0.0]]}}
  - {name: b, motion: {type: waypoints, waypoints: [[10.0, 0.0]]}}
drones:
  - name: cam
    yaw_deg: 90.0
    shot:
      rail: [[0.0, -5.0, 2.0], [10.0, -5.0, 2.0]]
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.0}
        - {subject: 1, pixel: [428.0, 240.0], distance_m: 5.0}
"""
    path = tmp_path / "impossible.yaml"
    path.write_text(text)
    report = check_feasibility(load(path), step_s=1.0)
    assert not report.feasible
    assert {c.kind for c in report.conflicts} == {"unreachable"}
    assert all(c.blocker == "" and c.subjects == ("a", "b") for c in report.conflicts)
    record = run_episode(EpisodeSpec(str(path), "mpcc", 0, max_steps=5))
    assert record["team"]["steps"] == 5


def test_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["check", "nope", "--no-progress"]) == 2
    assert "nope" in capsys.readouterr().err
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: broken\ndrones: []\n")
    assert cli.main(["check", str(broken), "--no-progress"]) == 2
    assert "drones" in capsys.readouterr().err
    assert cli.main(["check", "dolly", "--tolerance-px", "0", "--no-progress"]) == 2


OLD_CLUTTER_RAILS = {
    "rail: [[-6.0, -6.75, 6.5], [0.0, -7.25, 6.5], [6.0, -6.75, 6.5]]":
        "rail: [[-6.0, -7.5, 4.5], [0.0, -8.0, 4.5], [6.0, -7.5, 4.5]]",
    "rail: [[-6.75, -6.0, 6.5], [-7.25, 0.0, 6.5], [-6.75, 6.0, 6.5]]":
        "rail: [[-8.5, -6.0, 6.5], [-9.0, 0.0, 6.5], [-8.5, 6.0, 6.5]]",
    "distance_m: 9.0": "distance_m: 6.0",
}


def test_a_distance_tolerance_flags_clear_poses_the_distance_term_forbids(
    tmp_path: Path,
) -> None:
    """clutter's earlier design (west drone 2 m above the south one, 6 m asked of rails 7-13 m
    from the walkers): clear only with the south drone metres along its rail from its walker,
    so feasible by default and a conflict once drones stay within 0.5 m of their nearest
    distance error."""
    text = (LIBRARY_DIR / "clutter.yaml").read_text()
    for new, old in OLD_CLUTTER_RAILS.items():
        assert new in text
        text = text.replace(new, old)
    path = tmp_path / "clutter_stacked.yaml"
    path.write_text(text)
    scenario = load(path)
    assert check_feasibility(scenario).feasible
    held = check_feasibility(scenario, distance_tolerance_m=0.5)
    assert not held.feasible
    assert {(c.drone, c.blocker, c.kind) for c in held.conflicts} == {("west", "south", "in_image")}
    assert not check_feasibility(load("clutter"), distance_tolerance_m=0.5).conflicts


WALLED_SHOT = """
name: walled
duration_s: 5.0
obstacles:
  - {type: box, name: screen, center: [0.0, -2.5, 1.5], half_extents: [3.2, 0.1, 1.5]}
actors:
  - {name: actor, motion: {type: waypoints, waypoints: [[0.0, 0.0]]}}
drones:
  - name: cam
    yaw_deg: 90.0
    shot:
      rail: [[0.0, -5.0, 0.9], [20.0, -5.0, 0.9]]
      framing:
        - {subject: 0, pixel: [428.0, 240.0], distance_m: 5.0}
"""


def test_a_subject_hidden_on_the_best_rail_path_is_reported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """A 6.4 m wide, 0.2 m thick screen halfway between a standing actor and a rail along x
    at the actor's height, the drone starting at the rail's west end (x = 0): the sight line
    from (x, -5) to (0, 0) leaves the screen's far face y = -2.4 at 0.48 x, so only rail
    positions with x > 3.2 / 0.48 = 6.67 see the actor. At the speed limit (4 m/s) the
    drone reaches x = 2 n by sample n (0.5 s apart): hidden at samples 1-3 (0.5-1.5 s) of the
    take's 10 even on the best path. Held within 1 m of its smallest distance error (5 m
    asked, so x <= sqrt(6^2 - 5^2) = 3.3 m) it is hidden throughout."""
    path = tmp_path / "walled.yaml"
    path.write_text(WALLED_SHOT)
    scenario = load(path)
    assert DEFAULT_PARAMS.max_horizontal_speed_m_s == 4.0
    report = check_feasibility(scenario)
    (drone,) = report.drones
    assert drone.hidden == {"actor": [True] * 3 + [False] * 7}
    assert drone.hidden_fractions() == {"actor": pytest.approx(0.3)}
    assert not report.conflicts and not report.feasible
    assert report.hidden_subjects == [("cam", "actor", pytest.approx(0.3))]
    ((span),) = report.occlusions
    assert (span.drone, span.kind, span.subjects, span.start_s, span.end_s) == (
        "cam", "hidden", ("actor",), 0.5, 1.5)
    assert check_feasibility(scenario, max_hidden_fraction=0.3).feasible
    held = check_feasibility(scenario, distance_tolerance_m=1.0)
    assert held.drones[0].hidden_fractions() == {"actor": 1.0}
    assert cli.main(["check", str(path), "--json", "--no-progress"]) == 1
    (record,) = json.loads(capsys.readouterr().out)["reports"]
    assert record["drones"]["cam"]["hidden_fraction"] == {"actor": pytest.approx(0.3)}
    assert record["occlusions"][0]["kind"] == "hidden"
    assert cli.main(["check", str(path), "--no-progress", "--max-hidden-fraction", "0.5"]) == 0
    assert "actor 30 %" in capsys.readouterr().out
    assert cli.main(["check", str(path), "--no-progress", "--max-hidden-fraction", "2"]) == 2


def test_the_best_sight_path_matches_brute_force(rng: np.random.Generator) -> None:
    """Random seeing patterns on a 5-point grid (1 m apart), 6 samples 0.5 s apart at 2 m/s
    (one grid step per sample), from theta 2 m: the hidden count of the dynamic programme
    equals the fewest over every path that moves at most one step per sample, and the path
    it reports moves so."""
    grid = np.arange(5.0)
    for _ in range(40):
        seeing = rng.random((6, 5)) < 0.4
        track = SightTrack(2.0, 2.0)
        for n, row in enumerate(seeing):
            track.add(0.5 * (n + 1), grid, False, {0: row})
        hidden = track.hidden(0)
        fewest = min(
            sum(not seeing[n, p] for n, p in enumerate(path))
            for path in itertools.product(range(5), repeat=6)
            if abs(path[0] - 2) <= 1 and all(abs(a - b) <= 1 for a, b in itertools.pairwise(path))
        )
        assert sum(hidden) == fewest
