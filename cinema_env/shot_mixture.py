"""`ShotMixture`: a Gymnasium env that flies one of several one-drone shots per episode.

For training on many shots (e.g. procedural ones, ``generated:0-63:1``): every `reset(seed)`
picks a shot from the seed (``seed % len(shots)`` through a fixed permutation, so consecutive
seeds spread over the shots and the same seed always flies the same shot and episode) and
delegates the episode to that shot's `SingleDroneEnv`, built on first use and kept in a
least-recently-used cache of `cache_size` envs (older ones are closed). Every shot must give
the same observation and action spaces (checked when its env is built; a ValueError names
the shot). `info["scenario"]` names the episode's shot.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from cinema_env.scene import Scenario
from cinema_env.single import SingleDroneEnv

ShotName = str | Path | Scenario


class ShotMixture(gymnasium.Env):
    """One learning drone flying a different shot of `shots` each episode."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, shots: Sequence[ShotName], *, cache_size: int = 16,
                 render_mode: str | None = None, **env_kwargs: Any) -> None:
        if not shots:
            raise ValueError("ShotMixture needs at least one shot")
        if cache_size < 1:
            raise ValueError(f"cache_size must be >= 1, got {cache_size}")
        self.shots = list(shots)
        self.cache_size = cache_size
        self.render_mode = render_mode
        self._env_kwargs = env_kwargs
        self._order = np.random.default_rng(len(self.shots)).permutation(len(self.shots))
        self._envs: OrderedDict[int, SingleDroneEnv] = OrderedDict()
        first = self._env(0)
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        self._active = first

    def shot_of(self, seed: int) -> int:
        """The index into `shots` that episode seed `seed` flies."""
        return int(self._order[seed % len(self.shots)])

    def _env(self, index: int) -> SingleDroneEnv:
        env = self._envs.pop(index, None)
        if env is None:
            env = SingleDroneEnv(self.shots[index], render_mode=self.render_mode,
                                 **self._env_kwargs)
            if hasattr(self, "observation_space") and (
                env.observation_space != self.observation_space
                or env.action_space != self.action_space
            ):
                env.close()
                raise ValueError(
                    f"shot {self._name(index)!r} gives observation space "
                    f"{env.observation_space.shape} and action space {env.action_space.shape}, "
                    f"the mixture's first shot {self.observation_space.shape} and "
                    f"{self.action_space.shape}: every shot needs one layout")
            while len(self._envs) >= self.cache_size:
                _, oldest = self._envs.popitem(last=False)
                oldest.close()
        self._envs[index] = env
        return env

    def _name(self, index: int) -> str:
        shot = self.shots[index]
        return shot.name if isinstance(shot, Scenario) else str(shot)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        index = self.shot_of(seed)
        self._active = self._env(index)
        observation, info = self._active.reset(seed=seed, options=options)
        return observation, {**info, "scenario": self._name(index)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return self._active.step(action)

    def render(self) -> np.ndarray | None:
        return self._active.render()

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()
