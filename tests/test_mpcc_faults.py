"""Solver faults in the closed loop: real solvers made to raise, to answer with NaN or late.

`FaultySolver` wraps a real solver (the RTI's compiled CasADi step with hpipm, or ipopt) and,
on the solve calls a script names, raises, corrupts the real answer or sleeps before giving
it. Each fault must end in a counted fallback with its reason, a finite action and an
episode that carries on; the fallback counts reach the suite's metrics.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

import cinema_env
from cinema_env.env import CinemaParallelEnv
from controllers.base import FAULT_REASONS
from controllers.mpcc import SOLVER_CACHE, MPCCPolicy, SolverCache
from controllers.mpcc_problem import ProblemConfig
from controllers.mpcc_solvers import Solver, SolveResult, SolverName
from scenarios.metrics import EpisodeRecorder

SLEEP_S = 0.3
BUDGET_S = 0.1
"""A budget far above any real solve here (1-20 ms) and far below the injected sleep."""

EXPECTED_REASON = {
    "raise_runtime": "solver_error", "raise_value": "solver_error", "raise_key": "solver_error",
    "returns_none": "solver_error", "wrong_size": "solver_error",
    "nan_first_input": "non_finite", "nan_last_input": "non_finite",
    "nan_multiplier": "non_finite", "inf_plan": "non_finite",
    "reports_failure": "solver_failed", "sleeps": "deadline",
}


class FaultySolver:
    """A real solver whose `script[k]` names the fault of its k-th solve (none: the real
    answer unchanged)."""

    def __init__(self, solver: Solver, script: dict[int, str]) -> None:
        self.solver = solver
        self.problem = solver.problem
        self.script = script
        self.calls = 0

    def solve(self, *args: Any) -> Any:
        fault = self.script.get(self.calls)
        self.calls += 1
        if fault == "raise_runtime":
            raise RuntimeError(".../casadi/core/function.cpp: Error in Function::call for "
                               "'mpcc_rti_step' [MXFunction]: NaN detected")
        if fault == "raise_value":
            raise ValueError("Invalid_Number_Detected")
        if fault == "raise_key":
            raise KeyError("return_status")
        if fault == "returns_none":
            return None
        result: SolveResult = self.solver.solve(*args)
        inputs = self.problem.input_index
        if fault == "nan_first_input":
            result.w[inputs[0, 0]] = math.nan
        elif fault == "nan_last_input":
            result.w[inputs[-1, -1]] = math.nan
        elif fault == "nan_multiplier":
            result.lam_g[len(result.lam_g) // 2] = math.nan
        elif fault == "inf_plan":
            result.w[len(result.w) // 2] = math.inf
        elif fault == "wrong_size":
            result.w = result.w[:-1]
        elif fault == "reports_failure":
            result.success, result.status = False, "Maximum_Iterations_Exceeded"
        elif fault == "sleeps":
            time.sleep(SLEEP_S)
        return result


class FaultyCache(SolverCache):
    """The shared cache's real solvers, drone `faulty`'s (the `index`-th built for this
    policy) wrapped in a `FaultySolver`."""

    def __init__(self, script: dict[int, str], faulty: int = 0) -> None:
        super().__init__()
        self.script, self.faulty = script, faulty
        self.wrapped: list[FaultySolver] = []
        self._handed_out = 0

    def get(self, config: ProblemConfig, name: SolverName) -> Solver:
        solver = SOLVER_CACHE.get(config, name)
        index, self._handed_out = self._handed_out, self._handed_out + 1
        if index != self.faulty:
            return solver
        wrapped = FaultySolver(solver, self.script)
        self.wrapped.append(wrapped)
        return wrapped


def _episode(env: CinemaParallelEnv, policy: MPCCPolicy, steps: int, seed: int = 0
             ) -> tuple[EpisodeRecorder, list[dict[str, np.ndarray]]]:
    observations, _ = env.reset(seed=seed)
    policy.reset(seed)
    recorder = EpisodeRecorder(env.possible_agents, env.control_dt_s)
    taken = []
    for _ in range(steps):
        actions = policy.act(observations)
        taken.append(actions)
        observations, rewards, terminations, truncations, infos = env.step(actions)
        recorder.record(actions, rewards, infos, 0.0, 0.0, policy.last_stats)
        if not env.agents:
            break
    recorder.finish(any(terminations.values()), any(truncations.values()))
    return recorder, taken


def test_every_injected_fault_is_a_counted_fallback_and_the_episode_carries_on() -> None:
    """Every fault kind, three times each, on drone 0 of a two-drone shot: 33 counted
    fallbacks on drone 0 with the right reasons; drone 1, planning after drone 0 in each
    step, skips its solve in the three steps whose budget drone 0's slow solve spent (and
    has no other fallback)."""
    kinds = list(EXPECTED_REASON)
    script = {10 + 4 * k: kinds[k % len(kinds)] for k in range(3 * len(kinds))}
    cache = FaultyCache(script)
    env = cinema_env.parallel_env("two_drone_visibility")
    policy = MPCCPolicy(env.scenario, solver="rti", solve_budget_s=BUDGET_S, cache=cache)
    steps = max(script) + 10
    recorder, taken = _episode(env, policy, steps)
    env.close()
    assert len(taken) == steps, "the episode ran to the end"
    for actions in taken:
        for action in actions.values():
            assert action.dtype == np.float32 and action.shape == (6,)
            assert np.isfinite(action).all() and np.all(np.abs(action) <= 1.0)
    expected = dict.fromkeys(FAULT_REASONS, 0)
    for kind in script.values():
        expected[EXPECTED_REASON[kind]] += 1
    reasons = policy.fallback_reasons
    # (A real solve slower than the budget on a loaded machine would add a deadline fallback.)
    assert {k: v for k, v in reasons["drone_0"].items() if k != "deadline"} == {
        k: v for k, v in expected.items() if k != "deadline"
    }
    assert reasons["drone_0"]["deadline"] >= expected["deadline"]
    assert reasons["drone_1"]["deadline"] >= 3
    assert sum(reasons["drone_1"].values()) == reasons["drone_1"]["deadline"]
    counts = policy.fallback_counts["drone_0"]
    assert counts["shifted"] + counts["hover"] == sum(reasons["drone_0"].values())
    assert counts["shifted"] > 0
    summary = recorder.summary()
    for agent in ("drone_0", "drone_1"):
        assert summary[agent]["fallbacks"] == sum(reasons[agent].values())
        for reason, count in reasons[agent].items():
            assert summary[agent][f"fallbacks_{reason}"] == count


@pytest.mark.parametrize("kind", ["raise_runtime", "nan_first_input", "reports_failure"])
def test_a_solver_that_always_fails_gives_brake_and_hover_and_an_alarm(kind: str) -> None:
    """No solve ever succeeds (from the cold start on): the drone brakes to a hover with
    finite actions, every step counts its reason, and the alarm rises."""
    steps = 20
    cache = FaultyCache(dict.fromkeys(range(steps), kind))
    env = cinema_env.parallel_env("dolly")
    policy = MPCCPolicy(env.scenario, solver="rti", alarm_after=3, cache=cache)
    _, taken = _episode(env, policy, steps)
    env.close()
    assert all(np.isfinite(a["drone_0"]).all() for a in taken)
    assert policy.fallback_counts["drone_0"] == {"none": 0, "shifted": 0, "hover": steps}
    assert policy.fallback_reasons["drone_0"][EXPECTED_REASON[kind]] == steps
    assert policy.last_stats["drone_0"].alarm


def test_ipopt_raising_inside_casadi_falls_back() -> None:
    """The full NLP (ipopt, a real CasADi nlpsol) with an exception at its third solve."""
    cache = FaultyCache({2: "raise_value", 4: "nan_first_input"})
    env = cinema_env.parallel_env("dolly")
    policy = MPCCPolicy(env.scenario, solver="ipopt", solve_budget_s=math.inf, cache=cache)
    _, taken = _episode(env, policy, 8)
    env.close()
    assert len(taken) == 8 and all(np.isfinite(a["drone_0"]).all() for a in taken)
    reasons = policy.fallback_reasons["drone_0"]
    assert reasons["solver_error"] == 1 and reasons["non_finite"] == 1


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_a_non_finite_observation_never_gives_a_non_finite_action() -> None:
    """NaN in an observation (a broken sensor feed): the solver's data are not finite, the
    drone falls back to a finite command, and the next good observation plans again."""
    env = cinema_env.parallel_env("dolly")
    policy = MPCCPolicy(env.scenario, solver="rti", solve_budget_s=math.inf)
    observations, _ = env.reset(seed=0)
    for _ in range(5):
        observations, *_ = env.step(policy.act(observations))
    for poison in (math.nan, math.inf):
        bad = {a: np.full_like(o, poison) for a, o in observations.items()}
        action = policy.act(bad)["drone_0"]
        assert np.isfinite(action).all()
        assert policy.last_stats["drone_0"].fallback != "none"
    observations, *_ = env.step(policy.act(observations))
    policy.act(observations)
    assert policy.last_stats["drone_0"].fallback == "none"
    garbage = {"drone_0": np.zeros(3)}  # the wrong length: the policy's own code fails
    assert np.isfinite(policy.act(garbage)["drone_0"]).all()
    assert policy.last_stats["drone_0"].fallback_reason == "policy_error"
    env.close()


def test_the_default_solve_budget_is_the_control_period_less_a_margin() -> None:
    scenario = cinema_env.parallel_env("dolly").scenario
    period = 1.0 / scenario.control_hz
    budget = MPCCPolicy(scenario).solve_budget_s
    assert 0.5 * period < budget < period
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="solve_budget_s"):
            MPCCPolicy(scenario, solve_budget_s=bad)


_TEAM_BUDGET_S = 1.0
_TEAM_SLEEP_S = 1.5
"""A four-drone step's budget far above its real solves even on a loaded machine (4 x 5-30
ms), and a sleep far above the budget."""


class _RecordingSolver:
    """A real solver that appends its drone's index to `log` at every solve and sleeps past
    the budget at the solve calls listed in `slow`."""

    def __init__(self, solver: Solver, drone: int, log: list[int], slow: set[int]) -> None:
        self.solver, self.problem = solver, solver.problem
        self.drone, self.log, self.slow, self.calls = drone, log, slow, 0

    def solve(self, *args: Any) -> Any:
        self.log.append(self.drone)
        if self.calls in self.slow:
            time.sleep(_TEAM_SLEEP_S)
        self.calls += 1
        return self.solver.solve(*args)


class _RecordingCache(SolverCache):
    def __init__(self, log: list[int], slow: dict[int, set[int]]) -> None:
        super().__init__()
        self.log, self.slow, self._handed_out = log, slow, 0

    def get(self, config: ProblemConfig, name: SolverName) -> Solver:
        drone, self._handed_out = self._handed_out, self._handed_out + 1
        return _RecordingSolver(
            SOLVER_CACHE.get(config, name), drone, self.log, self.slow.get(drone, set())
        )


def test_the_drones_the_budget_skipped_solve_first_at_the_next_step() -> None:
    """Four drones; drone 1's 6th solve sleeps past the budget: its answer is late and the
    turns of drones 2 and 3 in that step are skipped. In the next step the three stale plans
    (drones 1, 2, 3) are solved before drone 0's; in every other step all four solve in
    index order."""
    log: list[int] = []
    env = cinema_env.parallel_env("four_drones")
    policy = MPCCPolicy(
        env.scenario, solver="rti", solve_budget_s=_TEAM_BUDGET_S,
        cache=_RecordingCache(log, {1: {5}}),
    )
    observations, _ = env.reset(seed=0)
    policy.reset(0)
    per_step = []
    for _ in range(9):
        before = len(log)
        observations, *_ = env.step(policy.act(observations))
        per_step.append(log[before:])
    env.close()
    assert per_step[5] == [0, 1], "drones 2 and 3 skipped in the step drone 1 overran"
    assert [policy.fallback_reasons[f"drone_{i}"]["deadline"] for i in range(4)] == [0, 1, 1, 1]
    assert per_step[6] == [1, 2, 3, 0], "the stale plans go first"
    assert all(step == [0, 1, 2, 3] for k, step in enumerate(per_step) if k not in (5, 6))
