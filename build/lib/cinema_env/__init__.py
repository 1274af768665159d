"""cinema-env: multi-drone aerial cinematography in PyBullet (Nägeli et al., TOG 2017).

PettingZoo module convention: `cinema_env.parallel_env(scenario)` and `cinema_env.env(scenario)`
(the AEC form). Importing the package registers the Gymnasium env
``cinema_env/SingleDrone-v0`` (one learning drone; default shot `dolly`).
"""

from __future__ import annotations

import gymnasium

from cinema_env.env import CinemaParallelEnv, env, parallel_env

__version__ = "0.1.0"

SINGLE_DRONE_ID = "cinema_env/SingleDrone-v0"

if SINGLE_DRONE_ID not in gymnasium.registry:
    gymnasium.register(id=SINGLE_DRONE_ID, entry_point="cinema_env.single:SingleDroneEnv")

__all__ = ["SINGLE_DRONE_ID", "CinemaParallelEnv", "env", "parallel_env"]
