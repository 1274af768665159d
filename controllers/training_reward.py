"""What a learner is trained on besides the env's own reward (options of ``cinema train``).

Every number reported (the evaluation callback, `controllers.evaluation.evaluate_policy_on`,
the Monitor's episode returns) is the env's true return: these wrappers sit above
`VecMonitor` and change only the reward the learner's update sees.

- `LogCostReward` (``--training-reward log``): the env's reward is minus a step cost c that
  ranges over four orders of magnitude (a well-framed step costs about 0.3, a subject 700 px
  off about 200, a step is clipped at B = `CostWeights.step_cost_bound` = 1000), and an early
  end charges B for each lost step on top. Divided by one running return scale (VecNormalize),
  the well-framed and the poorly framed steps both round to zero beside a crash. The learner is
  instead given ``-log(1 + c)`` per step, ``-log(1 + B)`` per control step an early end
  loses and ``-log(1 + P)`` for a collision or leaving the volume (P =
  `CostWeights.collision_penalty`): monotone in each step's cost, so a cheaper step is still
  a better one, and flying on still never costs more than ending early (at most log(1 + B) a
  step). It is a different objective (a trade between steps weighs their costs' ratios, not
  differences), which is why the env's return is what every table reports.
- `TerminationPenalty` (``--termination-penalty P``): P more on a terminating step (not at the
  time limit), kept for runs recorded with it.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from cinema_env.costs import DEFAULT_WEIGHTS

TrainingReward = Literal["env", "log"]
TRAINING_REWARDS: tuple[TrainingReward, ...] = ("env", "log")


def _terminated(infos: list[dict[str, Any]], dones: np.ndarray) -> np.ndarray:
    """Which slots' episodes ended before the time limit this step."""
    return dones & ~np.array([info.get("TimeLimit.truncated", False) for info in infos])


class TerminationPenalty(VecEnvWrapper):
    """Training-reward shaping: subtract `penalty` on a step that terminates the episode."""

    def __init__(self, venv: VecEnv, penalty: float) -> None:
        super().__init__(venv)
        self.penalty = penalty

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        return observations, rewards - self.penalty * _terminated(infos, dones), dones, infos


class LogCostReward(VecEnvWrapper):
    """The learner's reward ``-log(1 + c)`` per step, with the env's early-end and collision
    charges as ``log(1 + B)`` per lost step and ``log(1 + P)`` (module docstring).

    Reads each slot's step cost c from its info's ``step_cost`` (the lean infos of
    `controllers.vec_adapter.lean_info`) and recovers the lost steps from the env's reward,
    ``-(min(c, B) + P [collided or left] + B n)``.
    """

    def __init__(self, venv: VecEnv, step_cost_bound: float = DEFAULT_WEIGHTS.step_cost_bound,
                 collision_penalty: float = DEFAULT_WEIGHTS.collision_penalty) -> None:
        super().__init__(venv)
        self.bound = step_cost_bound
        self.penalty = collision_penalty

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        return observations, self.transform(rewards, infos), dones, infos

    def transform(self, rewards: np.ndarray, infos: list[dict[str, Any]]) -> np.ndarray:
        """The learner's rewards for the env's `rewards` and the slots' `infos`."""
        out = np.empty(len(rewards), dtype=np.float32)
        log_bound, log_penalty = math.log1p(self.bound), math.log1p(self.penalty)
        for i, (reward, info) in enumerate(zip(rewards.tolist(), infos, strict=True)):
            if "step_cost" not in info:
                raise KeyError("--training-reward log needs each step's 'step_cost' in the "
                               "infos (the lean training infos carry it)")
            cost = min(float(info["step_cost"]), self.bound)
            crashed = bool(info.get("collisions")) or bool(info.get("left_volume"))
            charge = self.penalty if crashed else 0.0
            lost = max(0, round((-reward - cost - charge) / self.bound))
            out[i] = -(math.log1p(cost) + lost * log_bound + (log_penalty if crashed else 0.0))
        return out


def shaped(venv: VecEnv, training_reward: TrainingReward, termination_penalty: float) -> VecEnv:
    """`venv` under the configured training reward (training and evaluation stacks must match
    for VecNormalize's synchronisation; evaluation returns are read below it, from VecMonitor)."""
    if training_reward == "log":
        venv = LogCostReward(venv)
    if termination_penalty:
        venv = TerminationPenalty(venv, termination_penalty)
    return venv
