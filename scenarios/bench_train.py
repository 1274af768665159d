"""Measure training throughput: env steps per second during SB3's `learn`, per VecEnv size.

For each algorithm and each number of env copies, a fresh model (`controllers.rl_train`'s
hyperparameters and VecEnv stack, the learner's lean infos) learns for one warm-up rollout,
then `--steps` timesteps are timed; the figure is timesteps over wall time, evaluation-free.
With ``--full-infos`` (one-drone shots) each row is timed again with the env's whole info
dicts (metrics, costs, ground truth) going through the VecEnv, as they did before
`controllers.vec_adapter.LeanInfos`: the ratio is what trimming them buys. Prints a table, or
JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json
import time

from scenarios.cli_options import comma_list, int_at_least, require


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema bench-train``."""
    positive = int_at_least(1)
    parser.add_argument("--algos", type=comma_list(str, ("ppo", "sac")), default=["ppo"],
                        help="comma-separated, from ppo, sac")
    parser.add_argument("--scenario", default="dolly", help="shot(s) to train on")
    parser.add_argument("--n-envs", type=comma_list(positive), default=[1, 4],
                        help="comma-separated VecEnv sizes (DummyVecEnv)")
    parser.add_argument("--steps", type=positive, default=4096, help="timed timesteps")
    parser.add_argument("--full-infos", action="store_true",
                        help="also time each row with the env's whole info dicts")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def measure(algo: str, scenario: str, n_envs: int, steps: int, lean: bool = True) -> float:
    """Timesteps per second of `steps` timesteps of `learn` after one warm-up rollout."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from controllers import rl_train
    from controllers.rl import ALGORITHMS

    torch.set_num_threads(1)
    venv = VecNormalize(rl_train.make_vec_env(scenario, n_envs, subprocess=False,
                                              lean_infos=lean))
    try:
        params = rl_train.hyperparameters(algo, 10**6)  # type: ignore[arg-type]
        model = ALGORITHMS[algo]("MlpPolicy", venv, device="cpu", verbose=0, seed=0, **params)
        model.learn(params.get("n_steps", 1024) * n_envs)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        return steps / (time.perf_counter() - start)
    finally:
        venv.close()


def run(args: argparse.Namespace) -> int:
    """Measure and print; 0 on success."""
    require(("torch", "stable_baselines3"), "cinema bench-train")
    rows = []
    for algo in args.algos:
        for n in args.n_envs:
            row = {"algo": algo, "n_envs": n, "steps_per_s": measure(algo, args.scenario, n,
                                                                     args.steps)}
            if args.full_infos:
                row["full_infos_steps_per_s"] = measure(algo, args.scenario, n, args.steps,
                                                        lean=False)
                row["lean_over_full"] = row["steps_per_s"] / row["full_infos_steps_per_s"]
            rows.append(row)
    if args.json:
        print(json.dumps({"scenario": args.scenario, "results": rows}, indent=2))
        return 0
    print(f"{'algo':>6} {'n_envs':>7} {'steps/s':>10} {'full infos':>11} {'ratio':>6}")
    for r in rows:
        full = r.get("full_infos_steps_per_s")
        print(f"{r['algo']:>6} {r['n_envs']:>7} {r['steps_per_s']:>10.1f} "
              f"{'-' if full is None else f'{full:.1f}':>11} "
              f"{r.get('lean_over_full', float('nan')):>6.2f}")
    return 0
