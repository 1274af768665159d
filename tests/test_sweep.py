"""Training sweeps: seeds x grid, ranked, and the same runs on Ray as locally."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from controllers.executors import run_all  # noqa: E402
from controllers.rl_train import TrainConfig  # noqa: E402
from controllers.sweep import (  # noqa: E402
    SUMMARY_FILE,
    grid_points,
    median_index,
    point_label,
    sweep,
    t_interval_95,
)

LIBRARY = Path(__file__).resolve().parents[1] / "cinema_env" / "shotfile" / "library"


def _square(x: int) -> int:
    return x * x


def test_grid_points_labels_and_median() -> None:
    points = grid_points({"n_steps": [64, 128], "learning_rate": [1e-3]})
    assert points == [(("learning_rate", 1e-3), ("n_steps", 64)),
                      (("learning_rate", 1e-3), ("n_steps", 128))]
    assert point_label(points[0]) == "learning_rate=0.001,n_steps=64"
    assert grid_points({}) == [()] and point_label(()) == "default"
    assert median_index([5.0, 1.0, 3.0]) == 2
    assert median_index([4.0, 1.0, 3.0, 2.0]) == 3


def test_t_interval_matches_the_textbook_value() -> None:
    low, high = t_interval_95([1.0, 2.0, 3.0])
    # mean 2, sample std 1, t(0.975, 2) = 4.302653: 2 +- 4.302653 / sqrt(3)
    assert low == pytest.approx(2 - 4.302653 / 3**0.5, rel=1e-6)
    assert high == pytest.approx(2 + 4.302653 / 3**0.5, rel=1e-6)


def test_unknown_hyperparameters_and_executors_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown ppo hyperparameter 'learning_rat'"):
        TrainConfig(algo="ppo", out=tmp_path, overrides=(("learning_rat", 1.0),))
    with pytest.raises(ValueError, match="unknown executor 'slurm'"):
        run_all(_square, [1, 2], "slurm")  # type: ignore[arg-type]


def test_local_process_pool_keeps_the_order() -> None:
    assert run_all(_square, [3, 1, 2], "local", workers=2) == [9, 1, 4]


def test_a_ray_sweep_gives_the_same_runs_as_a_local_one(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    text = (LIBRARY / "dolly.yaml").read_text().replace("duration_s: 18.0", "duration_s: 1.0")
    shot = tmp_path / "short_dolly.yaml"
    shot.write_text(text)
    summaries = {}
    for executor in ("local", "ray"):
        base = TrainConfig(
            algo="ppo", out=tmp_path / executor, scenario=str(shot), steps=128, n_envs=1,
            dummy=True, eval_freq=64, eval_episodes=1, checkpoint_freq=10**6,
            progress_bar=False, overrides=(("batch_size", 32),),
        )
        summaries[executor] = sweep(base, [0, 1], {"n_steps": [64]}, executor, workers=2)
    local, ray = (summaries[e]["points"][0] for e in ("local", "ray"))
    assert [r["final_return"] for r in local["runs"]] == [r["final_return"] for r in ray["runs"]]
    assert local["median_seed"] == ray["median_seed"]
    saved = json.loads((tmp_path / "ray" / SUMMARY_FILE).read_text())
    assert saved["executor"] == "ray" and saved["best_point"] == "n_steps=64"
    from stable_baselines3 import PPO

    for seed in (0, 1):
        a = PPO.load(tmp_path / "local" / "n_steps=64" / f"seed_{seed}" / "model.zip")
        b = PPO.load(tmp_path / "ray" / "n_steps=64" / f"seed_{seed}" / "model.zip")
        for key, value in a.policy.state_dict().items():
            assert np.array_equal(value.numpy(), b.policy.state_dict()[key].numpy()), key
    run = json.loads((tmp_path / "ray" / "n_steps=64" / "seed_1" / "run.json").read_text())
    assert run["hyperparameters"]["n_steps"] == 64 and run["seed"] == 1
    assert "--set batch_size=32" in run["command"] and "--set n_steps=64" in run["command"]

    assert run["throughput"]["timesteps"] == 128 and run["throughput"]["steps_per_s"] > 0
    assert len(run["curve_wall_time_s"]) == 2  # evaluations at 64 and 128 steps
    from controllers.rl_report import main as report
    from controllers.rl_report import seed_curves

    steps, walls, returns = seed_curves(
        [tmp_path / "ray" / "n_steps=64" / f"seed_{s}" for s in (0, 1)])
    assert steps.tolist() == [64, 128] and returns.shape == (2, 2)
    assert np.all(np.diff(walls, axis=1) > 0)
    pytest.importorskip("matplotlib")
    png = tmp_path / "curves.png"
    assert report(["sweep", str(tmp_path / "ray"), "--png", str(png)]) == 0
    assert png.stat().st_size > 10_000
