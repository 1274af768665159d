"""`SingleDroneEnv`: the Gymnasium form of the cinematography env for one learning drone.

The learner is one drone of a `CinemaParallelEnv` (default `drone_0` of the one-drone `dolly`
shot); it gets that drone's observation, reward, termination and truncation. Other drones, if
the scenario has any, are flown by `other_policy`: any object with ``act(observations) ->
actions`` over the other agents (the `controllers.base.Policy` protocol), or None for a level
hover (zero action, and no zoom where a drone zooms).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import gymnasium
import numpy as np

from cinema_env.env import CinemaParallelEnv
from cinema_env.scene import Scenario

DEFAULT_SINGLE_SCENARIO = "dolly"


class _Acts(Protocol):
    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]: ...


class SingleDroneEnv(gymnasium.Env):
    """One learning camera drone in a (possibly multi-drone) shot."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scenario: str | Path | Scenario | None = None,
        render_mode: str | None = None,
        learner: str = "drone_0",
        other_policy: _Acts | None = None,
        **env_kwargs: Any,
    ) -> None:
        self.parallel = CinemaParallelEnv(
            DEFAULT_SINGLE_SCENARIO if scenario is None else scenario,
            render_mode=render_mode, **env_kwargs,
        )
        if learner not in self.parallel.possible_agents:
            raise ValueError(
                f"learner {learner!r} is not an agent of the scenario; agents are "
                f"{self.parallel.possible_agents}"
            )
        self.learner = learner
        self.other_policy = other_policy
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.parallel.metadata["render_fps"]}
        self.observation_space = self.parallel.observation_space(learner)
        self.action_space = self.parallel.action_space(learner)
        self._others: dict[str, np.ndarray] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self.parallel.reset(seed=seed, options=options)
        if self.other_policy is not None and hasattr(self.other_policy, "reset"):
            self.other_policy.reset(seed)
        self._others = {a: o for a, o in observations.items() if a != self.learner}
        return observations[self.learner], infos[self.learner]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        actions = {self.learner: action}  # checked by the parallel env, by name
        if self._others:
            if self.other_policy is None:
                actions.update({
                    a: np.zeros(self.parallel.action_space(a).shape) for a in self._others
                })
            else:
                actions.update(self.other_policy.act(self._others))
        observations, rewards, terminations, truncations, infos = self.parallel.step(actions)
        self._others = {a: o for a, o in observations.items() if a != self.learner}
        return (
            observations[self.learner],
            rewards[self.learner],
            terminations[self.learner],
            truncations[self.learner],
            infos[self.learner],
        )

    def render(self) -> np.ndarray | None:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()
