"""Run independent tasks one after another, in local processes, or as Ray tasks.

``local`` runs them in this process in order (workers = 1) or in a process pool of `workers`;
``ray`` submits each as a Ray task of one CPU to the cluster ``ray.init()`` finds (a local one
of `workers` CPUs when none is running) and shuts down a cluster it started. The results come
back in the order of the inputs either way; a task's exception is raised in the caller.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from collections.abc import Callable, Sequence
from typing import Literal, TypeVar

Executor = Literal["local", "ray"]
EXECUTORS: tuple[Executor, ...] = ("local", "ray")

Config = TypeVar("Config")
Result = TypeVar("Result")


def run_all(task: Callable[[Config], Result], configs: Sequence[Config], executor: Executor,
            workers: int = 1) -> list[Result]:
    """`[task(c) for c in configs]`, run by `executor` with at most `workers` at once."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if executor == "local":
        if workers == 1 or len(configs) <= 1:
            return [task(c) for c in configs]
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
            return list(pool.map(task, configs))
    if executor == "ray":
        return _run_on_ray(task, configs, workers)
    raise ValueError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")


def _run_on_ray(task: Callable[[Config], Result], configs: Sequence[Config],
                workers: int) -> list[Result]:
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1)(task)
        return list(ray.get([remote.remote(c) for c in configs]))
    finally:
        if started:
            ray.shutdown()
