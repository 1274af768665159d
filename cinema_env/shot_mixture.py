"""Shot mixtures: envs that fly one of several shots per episode, for one drone or a team.

For training on many shots (e.g. procedural ones, ``generated:0-63:1`` or ``:2``): every
`reset(seed)` picks a shot from the seed (``seed % len(shots)`` through a fixed permutation, so
consecutive seeds spread over the shots and the same seed always flies the same shot and
episode) and delegates the episode to that shot's env, built on first use and kept in a
least-recently-used cache of `cache_size` envs (older ones are closed). Every shot must give
the same observation and action spaces (checked when its env is built; a ValueError names the
shot).

- `ShotMixture`: a Gymnasium env over one-drone shots (`SingleDroneEnv`); `info["scenario"]`
  names the episode's shot.
- `TeamShotMixture`: a PettingZoo ParallelEnv over shots with the same drones and subjects
  (`CinemaParallelEnv`, e.g. for one policy shared by a team); every agent's reset info names
  the shot under ``"scenario"``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import Scenario
from cinema_env.single import SingleDroneEnv

ShotName = str | Path | Scenario
Env = TypeVar("Env", SingleDroneEnv, CinemaParallelEnv)


class _ShotCache(Generic[Env]):
    """The shots, the seed-to-shot map and the cache of their envs, built by `build` and
    described (for the one-layout check) by `describe`."""

    def __init__(self, shots: Sequence[ShotName], cache_size: int,
                 build: Callable[[ShotName], Env], describe: Callable[[Env], Any]) -> None:
        if not shots:
            raise ValueError("a shot mixture needs at least one shot")
        if cache_size < 1:
            raise ValueError(f"cache_size must be >= 1, got {cache_size}")
        self.shots = list(shots)
        self.cache_size = cache_size
        self._build: Callable[[ShotName], Env] = build
        self._describe: Callable[[Env], Any] = describe
        self._order = np.random.default_rng(len(self.shots)).permutation(len(self.shots))
        self.first: Env = build(self.shots[0])
        self._layout = describe(self.first)
        self._envs: OrderedDict[int, Env] = OrderedDict([(0, self.first)])

    def shot_of(self, seed: int) -> int:
        """The index into `shots` that episode seed `seed` flies."""
        return int(self._order[seed % len(self.shots)])

    def name(self, index: int) -> str:
        shot = self.shots[index]
        return shot.name if isinstance(shot, Scenario) else str(shot)

    def env(self, index: int) -> Env:
        """Shot `index`'s env, built (and checked against the first's spaces) on first use."""
        env = self._envs.pop(index, None)
        if env is None:
            env = self._build(self.shots[index])
            layout = self._describe(env)
            if layout != self._layout:
                env.close()
                raise ValueError(
                    f"shot {self.name(index)!r} gives spaces {layout}, the mixture's first "
                    f"shot {self._layout}: every shot needs one layout")
            while len(self._envs) >= self.cache_size:
                _, oldest = self._envs.popitem(last=False)
                oldest.close()
        self._envs[index] = env
        return env

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


def _single_spaces(env: SingleDroneEnv) -> Any:
    return (env.observation_space.shape, env.action_space.shape)


def _team_spaces(env: CinemaParallelEnv) -> Any:
    return tuple((a, env.observation_space(a).shape, env.action_space(a).shape)
                 for a in env.possible_agents)


class ShotMixture(gymnasium.Env):
    """One learning drone flying a different shot of `shots` each episode."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, shots: Sequence[ShotName], *, cache_size: int = 16,
                 render_mode: str | None = None, **env_kwargs: Any) -> None:
        self.render_mode = render_mode
        self._cache = _ShotCache(
            shots, cache_size,
            lambda shot: SingleDroneEnv(shot, render_mode=render_mode, **env_kwargs),
            _single_spaces,
        )
        first = self._cache.first
        self.shots = self._cache.shots
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        self._active = first

    def shot_of(self, seed: int) -> int:
        """The index into `shots` that episode seed `seed` flies."""
        return self._cache.shot_of(seed)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        index = self.shot_of(seed)
        self._active = self._cache.env(index)
        observation, info = self._active.reset(seed=seed, options=options)
        return observation, {**info, "scenario": self._cache.name(index)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return self._active.step(action)

    def render(self) -> np.ndarray | None:
        return self._active.render()

    def close(self) -> None:
        self._cache.close()


class TeamShotMixture(ParallelEnv):
    """A team flying a different shot of `shots` (same drones and subjects) each episode."""

    metadata = {"render_modes": ["rgb_array"], "name": "cinema_team_mixture_v0"}

    def __init__(self, shots: Sequence[ShotName], *, cache_size: int = 8,
                 **env_kwargs: Any) -> None:
        self._cache = _ShotCache(shots, cache_size,
                                 lambda shot: CinemaParallelEnv(shot, **env_kwargs),
                                 _team_spaces)
        self.shots = self._cache.shots
        self._active = self._cache.first
        self.render_mode = self._active.render_mode
        self.possible_agents = list(self._active.possible_agents)
        self.agents: list[str] = []
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> gymnasium.Space:
        return self._active.observation_space(agent)

    def action_space(self, agent: str) -> gymnasium.Space:
        return self._active.action_space(agent)

    def shot_of(self, seed: int) -> int:
        """The index into `shots` that episode seed `seed` flies."""
        return self._cache.shot_of(seed)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is None:
            seed = int(self._rng.integers(0, 2**31 - 1))
        index = self.shot_of(seed)
        self._active = self._cache.env(index)
        observations, infos = self._active.reset(seed=seed, options=options)
        self.agents = list(self._active.agents)
        name = self._cache.name(index)
        return observations, {a: {**info, "scenario": name} for a, info in infos.items()}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        result = self._active.step(actions)
        self.agents = list(self._active.agents)
        return result

    def render(self) -> Any:
        return self._active.render()

    def close(self) -> None:
        self._cache.close()
