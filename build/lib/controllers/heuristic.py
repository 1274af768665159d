"""A look-at / follow-rail baseline that acts on observations only.

Camera: P-laws turn the camera (body yaw plus gimbal) so that the weighted centroid of the
framed subjects appears at the weighted mean of their target pixels; the gimbal yaw is driven
back to zero by the body yaw, so the drone faces its subjects. Position: a P-law on the vector
to a point on the rail (the closest point for beta = 0, the first lookahead point for beta > 0)
gives a velocity reference, tracked through `velocity_tracking_action`.
"""

from __future__ import annotations

import math

import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.model import (
    DEFAULT_PARAMS,
    U_GIMBAL_PITCH_RATE,
    U_GIMBAL_YAW_RATE,
    U_YAW_RATE,
    QuadrotorParams,
    action_to_input,
    clip_action,
    input_to_action,
)
from cinema_env.observation import ObservationLayout
from cinema_env.scene import Scenario
from controllers.base import velocity_tracking_action


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class HeuristicPolicy:
    """Look at the framed subjects, follow the rail (gains in 1/s)."""

    def __init__(
        self, scenario: Scenario, *, intrinsics: Intrinsics = BEBOP2_INTRINSICS,
        params: QuadrotorParams = DEFAULT_PARAMS, yaw_gain_per_s: float = 2.0,
        gimbal_gain_per_s: float = 3.0, position_gain_per_s: float = 1.0,
        velocity_gain_per_s: float = 2.0, cruise_speed_m_s: float = 1.5,
    ) -> None:
        self.layout = ObservationLayout(len(scenario.actors), len(scenario.drones))
        self.intrinsics = intrinsics
        self.params = params
        self.yaw_gain = yaw_gain_per_s
        self.gimbal_gain = gimbal_gain_per_s
        self.position_gain = position_gain_per_s
        self.velocity_gain = velocity_gain_per_s
        self.cruise_speed = cruise_speed_m_s

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to forget."""

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {agent: self._act_one(obs).astype(np.float32) for agent, obs in observations.items()}

    def _act_one(self, obs: np.ndarray) -> np.ndarray:
        f = self.layout.split(obs)
        yaw = float(f["attitude"][2])
        # Position: P-law to the rail point, capped at the cruise speed.
        target = f["rail_lookahead"][0] if f["beta"][0] > 0 else f["rail_closest"]
        v_ref = self.position_gain * target
        speed = float(np.linalg.norm(v_ref[:2]))
        if speed > self.cruise_speed:
            v_ref = v_ref * (self.cruise_speed / speed)
        action = velocity_tracking_action(
            f["velocity"][:2], yaw, v_ref[:2], float(v_ref[2]), self.velocity_gain, self.params
        )
        # Camera: weighted centroid of framed subjects at the weighted mean target pixel.
        framing = f["framing"]
        weights = framing[:, 3] + framing[:, 4]
        if np.sum(weights) <= 0:
            return action
        weights = weights / np.sum(weights)
        centroid = weights @ f["subjects"][:, 0:3]
        pixel = weights @ framing[:, 0:2]
        intr = self.intrinsics
        bearing = math.atan2(centroid[1], centroid[0])
        depression = math.atan2(-centroid[2], math.hypot(centroid[0], centroid[1]))
        camera_yaw_ref = bearing + math.atan((pixel[0] - intr.cx) / intr.fx)
        gimbal_pitch_ref = depression - math.atan((pixel[1] - intr.cy) / intr.fy)
        gimbal_pitch, gimbal_yaw = float(f["gimbal"][0]), float(f["gimbal"][1])
        u = action_to_input(action, self.params)
        u[U_YAW_RATE] = self.yaw_gain * _wrap(camera_yaw_ref - yaw)
        u[U_GIMBAL_YAW_RATE] = -self.gimbal_gain * gimbal_yaw
        u[U_GIMBAL_PITCH_RATE] = self.gimbal_gain * (gimbal_pitch_ref - gimbal_pitch)
        return clip_action(input_to_action(u, self.params))
