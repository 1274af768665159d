"""A stable-baselines3 `VecEnv` over PettingZoo ParallelEnvs, for parameter-shared learning.

Each ParallelEnv with M agents contributes M consecutive slots (agent order:
`possible_agents`), so one policy acts for every drone; with several ParallelEnvs the slots are
concatenated (env 0's agents first). The ParallelEnvs run in this process or one subprocess
each (`subprocess=True`).

Episodes of `CinemaParallelEnv` end for every agent at once; the adapter then resets that
ParallelEnv itself (SB3 auto-reset semantics): each of its slots reports ``done``, its info
carries ``terminal_observation`` and ``TimeLimit.truncated`` (truncated and not terminated, so
SB3 bootstraps from the terminal observation), and the observation returned is the first of
the next episode.

Episode seeds come from a `SeedStream` per ParallelEnv, so that training and held-out
evaluation seeds never meet: `VecEnv.seed(s)` restarts ParallelEnv j's stream from ``s + j``.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

HELD_OUT_SEED_BASE = 1_000_000
"""Training episode seeds lie in [0, HELD_OUT_SEED_BASE); held-out evaluation seeds above."""


class SeedStream:
    """The integer seeds of successive episodes of one env.

    Training (``cycle == 0``): seeds drawn from [0, HELD_OUT_SEED_BASE) by a generator seeded
    with `seed`. Held-out (``cycle = n``): ``seed, seed + 1, ..., seed + n - 1`` over and over,
    so any n consecutive episodes cover the same n seeds.
    """

    def __init__(self, seed: int, cycle: int = 0) -> None:
        if cycle < 0:
            raise ValueError(f"cycle must be >= 0, got {cycle}")
        self.cycle = cycle
        self.restart(seed)

    def restart(self, seed: int) -> None:
        """Start the stream again from `seed`."""
        self._first = seed
        self._count = 0
        self._rng = np.random.default_rng(seed)

    def next(self) -> int:
        """The seed of the next episode."""
        if self.cycle:
            seed = self._first + self._count % self.cycle
            self._count += 1
            return seed
        return int(self._rng.integers(0, HELD_OUT_SEED_BASE))


def held_out_seeds(n: int) -> list[int]:
    """The `n` held-out evaluation seeds (never used in training)."""
    return list(range(HELD_OUT_SEED_BASE, HELD_OUT_SEED_BASE + n))


class SeededEpisodes(gymnasium.Wrapper):
    """A Gymnasium env whose every reset without a seed takes the next seed of a `SeedStream`.

    An explicit ``reset(seed=s)`` restarts the stream from s and uses its first seed.
    """

    def __init__(self, env: gymnasium.Env, stream: SeedStream) -> None:
        super().__init__(env)
        self.stream = stream

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self.stream.restart(seed)
        return self.env.reset(seed=self.stream.next(), options=options)


TRAINING_INFO_KEYS = ("TimeLimit.truncated", "progress_m", "collisions", "left_volume")
"""The info entries a learner's VecEnv passes on: the truncation flag SB3 needs (the VecEnv
adds ``terminal_observation``, VecMonitor ``episode``), progress and why an episode ended; the
env's metrics, costs and ground truth, which SB3's DummyVecEnv would deep-copy every step,
stay out of training (but for ``step_cost``, the step's total cost: `lean_info`)."""


def lean_info(info: dict[str, Any]) -> dict[str, Any]:
    """The `TRAINING_INFO_KEYS` entries of an env info dict, and the step's total cost
    ``costs["total"]`` as ``step_cost`` (for `controllers.training_reward.LogCostReward`)."""
    lean = {key: info[key] for key in TRAINING_INFO_KEYS if key in info}
    if "costs" in info:
        lean["step_cost"] = info["costs"]["total"]
    return lean


class LeanInfos(gymnasium.Wrapper):
    """A Gymnasium env whose infos keep only `TRAINING_INFO_KEYS` (for training VecEnvs)."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(seed=seed, options=options)
        return observation, lean_info(info)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, lean_info(info)


def _is_wrapped(env: Any, wrapper_class: type) -> bool:
    """Whether `env` or an env it wraps (through ``.env``) is a `wrapper_class`."""
    while env is not None:
        if isinstance(env, wrapper_class):
            return True
        env = getattr(env, "env", None)
    return False


class _Shard:
    """One ParallelEnv as M slots: stacked arrays in and out, auto-reset, seeded episodes."""

    def __init__(self, env: ParallelEnv, stream: SeedStream) -> None:
        self.env = env
        self.stream = stream
        self.agents = list(env.possible_agents)

    def reset(self, seed: int | None) -> tuple[np.ndarray, list[dict[str, Any]]]:
        if seed is not None:
            self.stream.restart(seed)
        observations, infos = self.env.reset(seed=self.stream.next())
        return self._stack(observations), [lean_info(infos.get(a, {})) for a in self.agents]

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        observations, rewards, terminations, truncations, infos = self.env.step(
            dict(zip(self.agents, actions, strict=True))
        )
        live = set(self.env.agents)
        if live and live != set(self.agents):
            raise RuntimeError(
                f"agents {sorted(set(self.agents) - live)} finished alone; the adapter needs "
                "episodes that end for every agent at once"
            )
        done = not live
        out_infos = []
        for agent in self.agents:
            info = lean_info(infos[agent])
            info["TimeLimit.truncated"] = bool(truncations[agent] and not terminations[agent])
            if done:
                info["terminal_observation"] = observations[agent]
            out_infos.append(info)
        stacked = self._stack(observations)
        if done:
            stacked, _ = self.reset(None)
        reward = np.array([rewards[a] for a in self.agents], dtype=np.float32)
        return stacked, reward, np.full(len(self.agents), done), out_infos

    def handle(self, command: str, data: Any) -> Any:
        """One VecEnv request: reset, step, spaces, get_attr, set_attr, env_method, is_wrapped."""
        if command == "reset":
            return self.reset(data)
        if command == "step":
            return self.step(data)
        if command == "spaces":
            return self.agents, [
                (self.env.observation_space(a), self.env.action_space(a)) for a in self.agents
            ]
        if command == "get_attr":
            return getattr(self.env, data)
        if command == "set_attr":
            return setattr(self.env, data[0], data[1])
        if command == "env_method":
            name, args, kwargs = data
            return getattr(self.env, name)(*args, **kwargs)
        if command == "is_wrapped":
            return _is_wrapped(self.env, data)
        raise ValueError(f"unknown command {command!r}")

    def close(self) -> None:
        self.env.close()

    def _stack(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([observations[a] for a in self.agents])


def _worker(remote: Connection, parent: Connection, factory: CloudpickleWrapper) -> None:
    """Subprocess loop: one `_Shard`, commands over a pipe, exceptions sent back."""
    parent.close()
    shard: _Shard = factory.var()
    while True:
        try:
            command, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if command == "close":
            shard.close()
            remote.close()
            break
        try:
            remote.send((True, shard.handle(command, data)))
        except Exception as error:  # noqa: BLE001 - re-raised in the parent process
            remote.send((False, error))


class _RemoteShard:
    """A `_Shard` living in a subprocess, with the same calls (request, then result)."""

    def __init__(self, make_shard: Callable[[], _Shard], context: Any) -> None:
        self.remote, work_remote = context.Pipe()
        self.process = context.Process(
            target=_worker, args=(work_remote, self.remote, CloudpickleWrapper(make_shard)),
            daemon=True,
        )
        self.process.start()
        work_remote.close()

    def send(self, command: str, data: Any = None) -> None:
        self.remote.send((command, data))

    def receive(self) -> Any:
        ok, result = self.remote.recv()
        if not ok:
            raise result
        return result

    def close(self) -> None:
        self.remote.send(("close", None))
        self.process.join()


class ParallelVecEnv(VecEnv):
    """SB3 VecEnv whose slots are the agents of one or more PettingZoo ParallelEnvs.

    env_fns: factories of ParallelEnvs (each called once, in the worker when `subprocess`).
    All agents of all envs must share one observation space and one action space.
    subprocess: one worker process per ParallelEnv (start method `start_method`, default
    forkserver where available, as SB3's SubprocVecEnv). `stream_cycle`: 0 for training seed
    streams, n > 0 for held-out cycles of n seeds (`SeedStream`); `seed`: the first stream seed
    (ParallelEnv j starts from ``seed + j``).

    Slots of one ParallelEnv share it: `get_attr`, `set_attr`, `env_method` and
    `env_is_wrapped` act once per ParallelEnv and report that result for each requested slot.
    """

    def __init__(
        self, env_fns: Sequence[Callable[[], ParallelEnv]], *, subprocess: bool = False,
        start_method: str | None = None, seed: int = 0, stream_cycle: int = 0,
    ) -> None:
        if not env_fns:
            raise ValueError("ParallelVecEnv needs at least one env factory")
        makers = [
            _shard_maker(fn, SeedStream(seed + j, stream_cycle)) for j, fn in enumerate(env_fns)
        ]
        self._remote = subprocess
        if subprocess:
            method = start_method or (
                "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            )
            context = mp.get_context(method)
            self._shards: list[Any] = [_RemoteShard(make, context) for make in makers]
        else:
            self._shards = [make() for make in makers]
        described = self._broadcast("spaces", [None] * len(self._shards))
        self.agent_names = [list(agents) for agents, _ in described]
        spaces = [pair for _, pairs in described for pair in pairs]
        observation_space, action_space = spaces[0]
        for obs_space, act_space in spaces:
            if obs_space != observation_space or act_space != action_space:
                raise ValueError(
                    "parameter sharing needs one observation and one action space for every "
                    f"agent; got {obs_space} / {act_space} besides {observation_space} / "
                    f"{action_space}"
                )
        self._slices = []
        start = 0
        for agents in self.agent_names:
            self._slices.append(slice(start, start + len(agents)))
            start += len(agents)
        self._actions: np.ndarray | None = None
        self._closed = False
        super().__init__(start, observation_space, action_space)

    # -- the VecEnv protocol -------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        seeds = [self._seeds[s.start] for s in self._slices]
        results = self._broadcast("reset", seeds)
        self.reset_infos = [info for _, infos in results for info in infos]
        self._reset_seeds()
        self._reset_options()
        return np.concatenate([obs for obs, _ in results])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        results = self._broadcast("step", [self._actions[s] for s in self._slices])
        self._actions = None
        observations = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return observations, rewards, dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset: ParallelEnv j restarts its episode seeds from ``seed + j``.

        Returns the seed of every slot (the slots of one ParallelEnv share its seed)."""
        if seed is None:
            return [None] * self.num_envs
        self._seeds = [seed + j for j, s in enumerate(self._slices) for _ in range(s.start, s.stop)]
        return self._seeds

    def close(self) -> None:
        if self._closed:
            return
        for shard in self._shards:
            shard.close()
        self._closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._per_slot("get_attr", attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._per_slot("set_attr", (attr_name, value), indices)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        return self._per_slot("env_method", (method_name, method_args, method_kwargs), indices)

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return self._per_slot("is_wrapped", wrapper_class, indices)

    # -- internals -----------------------------------------------------------------------------

    def _shard_of(self, slot: int) -> int:
        return next(j for j, s in enumerate(self._slices) if s.start <= slot < s.stop)

    def _per_slot(self, command: str, data: Any, indices: VecEnvIndices) -> list[Any]:
        slots = list(self._get_indices(indices))
        shards = sorted({self._shard_of(i) for i in slots})
        results = dict(zip(shards, self._broadcast(command, [data] * len(shards), shards),
                           strict=True))
        return [results[self._shard_of(i)] for i in slots]

    def _broadcast(
        self, command: str, data: Sequence[Any], shards: Sequence[int] | None = None
    ) -> list[Any]:
        """Run `command` on the given shards (all by default), in parallel when remote."""
        chosen = list(range(len(self._shards))) if shards is None else list(shards)
        pairs = list(zip(chosen, data, strict=True))
        if not self._remote:
            return [self._shards[j].handle(command, d) for j, d in pairs]
        for j, d in pairs:
            self._shards[j].send(command, d)
        return [self._shards[j].receive() for j in chosen]


def _shard_maker(env_fn: Callable[[], ParallelEnv], stream: SeedStream) -> Callable[[], _Shard]:
    """A picklable factory of the `_Shard` over ``env_fn()``."""

    def make() -> _Shard:
        return _Shard(env_fn(), stream)

    return make
