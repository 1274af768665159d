"""PettingZoo's and Gymnasium's own checkers on every shot of the library.

Each shot is cut to `DURATION_S` so that every checker sees whole episodes (the end of an
episode, the agents' removal and a new reset) within its cycles; the library is read from its
directory, so a shot added there is checked too.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from pettingzoo.test import (
    api_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

import cinema_env
from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import Scenario
from cinema_env.shotfile import load, names

DURATION_S = 0.5
"""15 control steps at 30 Hz: the checkers' cycles below span two or more episodes."""
CYCLES = 40
RENDER_WIDTH_PX = 48

LIBRARY = names()


def short(name: str) -> Scenario:
    return dataclasses.replace(load(name), duration_s=DURATION_S)


def parallel_factory(name: str, **kwargs: Any) -> CinemaParallelEnv:
    return CinemaParallelEnv(short(name), render_width_px=RENDER_WIDTH_PX, **kwargs)


def aec_factory(name: str, **kwargs: Any) -> Any:
    return cinema_env.env(short(name), render_width_px=RENDER_WIDTH_PX, **kwargs)


@pytest.fixture(autouse=True)
def headless(monkeypatch: pytest.MonkeyPatch) -> None:
    """No display for these checks: render_test and check_env make several "human" envs, and
    PyBullet allows one GUI per process; headless, "human" runs in DIRECT mode."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_the_library_is_read_from_its_directory() -> None:
    assert len(LIBRARY) >= 8 and "house" in LIBRARY and "dolly" in LIBRARY


@pytest.mark.parametrize("name", LIBRARY)
def test_parallel_api_test(name: str) -> None:
    env = parallel_factory(name)
    parallel_api_test(env, num_cycles=CYCLES)
    env.close()


@pytest.mark.parametrize("name", LIBRARY)
def test_aec_api_test(name: str) -> None:
    env = aec_factory(name)
    api_test(env, num_cycles=CYCLES)
    env.close()


@pytest.mark.parametrize("name", LIBRARY)
def test_seed_test(name: str) -> None:
    seed_test(functools.partial(aec_factory, name), num_cycles=CYCLES)


@pytest.mark.parametrize("name", LIBRARY)
def test_parallel_seed_test(name: str) -> None:
    parallel_seed_test(functools.partial(parallel_factory, name), num_cycles=CYCLES)


@pytest.mark.parametrize("name", LIBRARY)
def test_render_test(name: str) -> None:
    render_test(functools.partial(aec_factory, name))


@pytest.mark.parametrize("name", LIBRARY)
def test_gymnasium_check_env_without_warnings(name: str) -> None:
    env = gymnasium.make(
        cinema_env.SINGLE_DRONE_ID, scenario=short(name), render_width_px=RENDER_WIDTH_PX
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_render_without_a_mode_returns_none_without_a_warning() -> None:
    env = parallel_factory("dolly")
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env.render() is None
    env.close()


def test_equal_episodes_give_equal_infos_and_unframed_subjects_a_zero() -> None:
    """house frames one subject per drone at first: the other's errors are 0.0, flagged by
    `framed`, and the infos of two equal runs are equal as the checkers compare them."""
    runs = []
    for _ in range(2):
        env = parallel_factory("house")
        observations, infos = env.reset(seed=3)
        trace = [infos]
        rng = np.random.default_rng(1)
        for _ in range(5):
            actions = {a: rng.uniform(-0.3, 0.3, 6).astype(np.float32) for a in env.agents}
            trace.append(env.step(actions)[4])
        runs.append(trace)
        env.close()
    assert data_equivalence(runs[0], runs[1], exact=True)
    for step in runs[0][1:]:
        for info in step.values():
            metrics = info["metrics"]
            framed = metrics["framed"]
            assert framed.dtype == bool and framed.any() and not framed.all()
            for key in ("framing_error_px", "distance_error_m"):
                values = metrics[key]
                assert np.all(np.isfinite(values)) and np.all(values[~framed] == 0.0)
                assert np.all(values[framed] != 0.0)
