"""Hostile actions: every bad action is refused by agent (and entry), and a refused step leaves
the episode exactly as a twin env that never saw it; copies made mid-episode say so.

The property test draws whole action dicts whose validity is known by construction (six
finite real numbers per live agent, no other keys) and checks both outcomes against a twin.
"""

from __future__ import annotations

import copy
import math
import pickle
from typing import Any

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cinema_env
from cinema_env.env import CinemaParallelEnv

SCENARIO = "two_drone_visibility"
AGENTS = ("drone_0", "drone_1")


@pytest.fixture(scope="module")
def twins() -> Any:
    envs = (cinema_env.parallel_env(SCENARIO), cinema_env.parallel_env(SCENARIO))
    yield envs
    for env in envs:
        env.close()


def _good(k: int) -> dict[str, np.ndarray]:
    return {a: np.full(6, 0.1 * math.sin(k + j), dtype=np.float32) for j, a in enumerate(AGENTS)}


def _same_next_steps(env: CinemaParallelEnv, twin: CinemaParallelEnv, steps: int = 3) -> None:
    for k in range(steps):
        ours, theirs = env.step(_good(k)), twin.step(_good(k))
        assert pickle.dumps(ours[:4]) == pickle.dumps(theirs[:4])
        assert np.array_equal(env.world.drone_states(), twin.world.drone_states())


def _reset(twins: tuple[CinemaParallelEnv, CinemaParallelEnv]) -> None:
    for env in twins:
        env.reset(seed=7)
        env.step(_good(-1))


HOSTILE = {
    "an (M, 6) array": (np.zeros((2, 6)), TypeError, "actions must be a dict"),
    "a list": ([np.zeros(6)] * 2, TypeError, "actions must be a dict"),
    "None for the whole": (None, TypeError, "actions must be a dict"),
    "None for an agent": ({"drone_0": np.zeros(6), "drone_1": None}, TypeError,
                          "'drone_1' is None"),
    "numeric strings": ({"drone_0": ["0.1"] * 6, "drone_1": np.zeros(6)}, TypeError,
                        "'drone_0' holds <U3"),
    "a numeric string": ({"drone_0": "0.1", "drone_1": np.zeros(6)}, TypeError,
                         "'drone_0' is of type str"),
    "booleans": ({"drone_0": np.ones(6, bool), "drone_1": np.zeros(6)}, TypeError,
                 "'drone_0' holds bool"),
    "complex": ({"drone_0": np.zeros(6) + 1j, "drone_1": np.zeros(6)}, TypeError,
                "'drone_0' holds complex128"),
    "None entry": ({"drone_0": [0, 0, 0, None, 0, 0], "drone_1": np.zeros(6)}, TypeError,
                   "'drone_0' entry 3 (yaw_rate) is of type NoneType"),
    "a bool entry": ({"drone_0": [0, 0, True, 0, 0, 0], "drone_1": np.zeros(6)}, TypeError,
                     "'drone_0' entry 2 (pitch_cmd) is a bool"),
    "a huge integer": ({"drone_0": [0, 10**400, 0, 0, 0, 0], "drone_1": np.zeros(6)},
                       ValueError, "'drone_0' entry 1 (roll_cmd) is inf"),
    "NaN": ({"drone_0": np.zeros(6), "drone_1": [0, 0, 0, 0, math.nan, 0]}, ValueError,
            "'drone_1' entry 4 (gimbal_pitch_rate) is nan"),
    "float32 inf": ({"drone_0": np.array([np.inf] + [0] * 5, np.float32),
                     "drone_1": np.zeros(6)}, ValueError, "'drone_0' entry 0 (vz) is inf"),
    "(6, 1)": ({"drone_0": np.zeros((6, 1)), "drone_1": np.zeros(6)}, ValueError,
               "'drone_0' must have shape (6,), got (6, 1)"),
    "ragged": ({"drone_0": [[0.0], [0.0, 1.0]], "drone_1": np.zeros(6)}, ValueError,
               "'drone_0' is not an array of numbers"),
    "a generator": ({"drone_0": (x for x in range(6)), "drone_1": np.zeros(6)}, TypeError,
                    "'drone_0' is of type generator"),
    "missing": ({"drone_0": np.zeros(6)}, ValueError, "missing action for agent 'drone_1'"),
    "unknown": ({**dict.fromkeys(AGENTS, np.zeros(6)), "drone_7": np.zeros(6)}, ValueError,
                "unknown agents 'drone_7'"),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_a_hostile_action_is_refused_by_name_and_changes_nothing(
    case: str, twins: tuple[CinemaParallelEnv, CinemaParallelEnv]
) -> None:
    actions, error_type, message = HOSTILE[case]
    _reset(twins)
    env, twin = twins
    with pytest.raises(error_type) as info:
        env.step(actions)
    assert message in str(info.value)
    _same_next_steps(env, twin)


def test_a_mid_episode_copy_needs_a_reset_and_then_runs_like_the_original() -> None:
    env = cinema_env.parallel_env(SCENARIO)
    env.reset(seed=3)
    env.step(_good(0))
    for copied in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        with pytest.raises(RuntimeError, match="copied .* mid-episode.*call reset"):
            copied.step(_good(1))
        with pytest.raises(RuntimeError, match="copied .* mid-episode"):
            copied.set_beta("drone_0", 0.2)
        copied.reset(seed=5)
        env.reset(seed=5)
        _same_next_steps(copied, env, steps=5)
        copied.close()
    env.close()


def test_the_single_drone_env_names_its_learner() -> None:
    single = gymnasium.make("cinema_env/SingleDrone-v0").unwrapped
    single.reset(seed=0)
    for bad, error_type in ((None, TypeError), ("0.1", TypeError), (["1"] * 6, TypeError),
                            (np.full(6, np.nan), ValueError), (np.zeros(5), ValueError)):
        with pytest.raises(error_type, match="'drone_0'"):
            single.step(bad)
    observation, reward, *_ = single.step(np.zeros(6, dtype=np.float32))
    assert np.isfinite(observation).all() and math.isfinite(reward)
    single.close()


# --- property: any action dict, valid or not, against a twin -------------------------------

_finite = st.floats(-3.0, 3.0, allow_nan=False)
_valid_action = st.one_of(
    st.lists(_finite, min_size=6, max_size=6).map(lambda v: np.array(v, np.float32)),
    st.lists(_finite, min_size=6, max_size=6).map(np.array),
    st.lists(st.integers(-2, 2), min_size=6, max_size=6),
    st.lists(st.one_of(_finite, st.integers(-1, 1)), min_size=6, max_size=6).map(tuple),
    st.lists(st.integers(-1, 1), min_size=6, max_size=6).map(lambda v: np.array(v, np.int16)),
)
_invalid_action = st.one_of(
    st.none(), st.text(max_size=8), st.just("0.5"),
    st.lists(st.just("0.1"), min_size=6, max_size=6),
    st.lists(_finite, min_size=0, max_size=12).filter(lambda v: len(v) != 6),
    st.lists(_finite, min_size=6, max_size=6).map(lambda v: np.array(v).reshape(2, 3)),
    st.tuples(st.lists(_finite, min_size=6, max_size=6), st.integers(0, 5),
              st.sampled_from([math.nan, math.inf, -math.inf, None, True, "x", 1j])).map(
        lambda t: [*t[0][: t[1]], t[2], *t[0][t[1] + 1 :]]
    ),
    st.lists(st.booleans(), min_size=6, max_size=6).map(lambda v: np.array(v)),
    st.lists(_finite, min_size=6, max_size=6).map(lambda v: np.array(v) * 1j),
)
_entry = st.one_of(
    _valid_action.map(lambda a: (a, True)), _invalid_action.map(lambda a: (a, False))
)
_action_dicts = st.tuples(
    st.fixed_dictionaries({}, optional={agent: _entry for agent in AGENTS}),
    st.dictionaries(st.sampled_from(["drone_2", "x", "", "drone_00"]), _entry, max_size=2),
)


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(drawn=_action_dicts)
def test_any_action_dict_is_stepped_or_refused_by_name_like_its_twin(
    drawn: tuple[dict[str, Any], dict[str, Any]],
    twins: tuple[CinemaParallelEnv, CinemaParallelEnv],
) -> None:
    own, extra = drawn
    actions = {key: value for key, (value, _) in (own | extra).items()}
    valid = not extra and set(own) == set(AGENTS) and all(ok for _, ok in own.values())
    _reset(twins)
    env, twin = twins
    if valid:
        step = env.step(actions)
        as_floats = {a: np.asarray(v, dtype=float) for a, v in actions.items()}
        assert pickle.dumps(step[:4]) == pickle.dumps(twin.step(as_floats)[:4])
    else:
        with pytest.raises((TypeError, ValueError)) as info:
            env.step(actions)
        named = [name for name in (*AGENTS, *extra) if repr(name) in str(info.value)]
        assert named or "actions must be a dict" in str(info.value), str(info.value)
    _same_next_steps(env, twin, steps=1)
