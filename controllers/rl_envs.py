"""The VecEnvs a learner trains and is evaluated on, from a shot name or a list of shots.

One drone: `cinema_env/SingleDrone-v0` copies, or `cinema_env.shot_mixture.ShotMixture` for
several shots; a team: `controllers.vec_adapter.ParallelVecEnv` over the shot's ParallelEnv or a
`cinema_env.shot_mixture.TeamShotMixture`. Every copy draws its episode seeds from its own
`SeedStream` (training) or cycles over the held-out seeds (evaluation).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import gymnasium
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

import cinema_env
from cinema_env.env import resolve_scenario
from cinema_env.procedural import expand_names
from cinema_env.shot_mixture import ShotMixture, TeamShotMixture
from controllers.vec_adapter import (
    HELD_OUT_SEED_BASE,
    LeanInfos,
    ParallelVecEnv,
    SeededEpisodes,
    SeedStream,
)


def _single_env(shots: tuple[str, ...], stream: SeedStream, lean: bool) -> gymnasium.Env:
    if len(shots) > 1:
        env: gymnasium.Env = ShotMixture(shots)
    else:
        env = gymnasium.make(cinema_env.SINGLE_DRONE_ID, scenario=shots[0])
    return SeededEpisodes(LeanInfos(env) if lean else env, stream)


def make_vec_env(
    scenario: str, n_envs: int, *, subprocess: bool, held_out: int = 0, lean_infos: bool = True
) -> VecEnv:
    """The (VecMonitor-wrapped) VecEnv of `n_envs` copies of `scenario`.

    One drone: copies of `cinema_env/SingleDrone-v0` in a Dummy/SubprocVecEnv, or of a
    `cinema_env.shot_mixture.ShotMixture` where `scenario` names several one-drone shots
    (comma-separated, ``generated:A-B:1`` ranges: `cinema_env.procedural.expand_names`);
    several drones: a `ParallelVecEnv` with one slot per drone, over copies of the shot or of a
    `cinema_env.shot_mixture.TeamShotMixture` where `scenario` names several. held_out = n > 0:
    episodes cycle over the n held-out seeds (evaluation); 0: training seed streams (restarted by
    ``VecEnv.seed``). lean_infos: one-drone infos trimmed to
    `controllers.vec_adapter.TRAINING_INFO_KEYS` (a team's always are).
    """
    shots = expand_names(scenario)
    n_drones = len(resolve_scenario(shots[0]).drones)
    first = HELD_OUT_SEED_BASE if held_out else 0
    if n_drones == 1:
        factories: list[Callable[[], gymnasium.Env]] = [
            functools.partial(_single_env, shots, SeedStream(first + j, held_out), lean_infos)
            for j in range(n_envs)
        ]
        venv: VecEnv = SubprocVecEnv(factories) if subprocess else DummyVecEnv(factories)
    else:
        make_team: Callable[[], ParallelEnv] = (
            functools.partial(TeamShotMixture, shots) if len(shots) > 1
            else functools.partial(cinema_env.parallel_env, shots[0]))
        team = [make_team] * n_envs
        venv = ParallelVecEnv(team, subprocess=subprocess, seed=first, stream_cycle=held_out)
    return VecMonitor(venv)
