"""The PyBullet world of cinema-env: drones with a firmware-like inner loop, kinematic actors,
static obstacles, collision events and pinhole-camera rendering."""

from cinema_env.sim.bare import (
    bare_loop_steps_per_s,
    floor_loop_steps_per_s,
    world_loop_steps_per_s,
)
from cinema_env.sim.cameras import overview_view, projection_matrix, render_view, view_matrix
from cinema_env.sim.contacts import BodyInfo, CollisionEvent, StepContacts
from cinema_env.sim.world import DroneFullStates, World

__all__ = [
    "BodyInfo",
    "CollisionEvent",
    "DroneFullStates",
    "StepContacts",
    "World",
    "bare_loop_steps_per_s",
    "floor_loop_steps_per_s",
    "world_loop_steps_per_s",
    "overview_view",
    "projection_matrix",
    "render_view",
    "view_matrix",
]
