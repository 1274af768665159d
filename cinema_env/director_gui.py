"""`GuiControls`: PyBullet's GUI (debug sliders and keys) driving a `cinema_env.director.Director`
in ``render_mode="human"``."""

from __future__ import annotations

import math

import numpy as np

from cinema_env.director import Director


class GuiControls:
    """PyBullet GUI sliders and keys driving a `Director` (``render_mode="human"`` only).

    Sliders: the drone being directed, its operator override (yaw rate and gimbal pitch rate,
    deg/s), its beta and its first framing target's pixel (u, v) and distance. A slider edits
    the shot only when it moves, so it never fights scheduled edits. Keys: ``f`` refocuses the
    selected drone on the next subject; ``space`` releases every override stick. It hides
    PyBullet's three camera-buffer previews and points the GUI camera as the overview camera
    (`cinema_env.overlays.overview_view_of`). Needs a display (tests/test_director_gui.py
    drives it under Xvfb).
    """

    def __init__(self, director: Director) -> None:
        import pybullet as pb

        self._pb = pb
        self.director = director
        client = director.env.world.client
        self._client = client
        env = director.env
        k, limits = env.intrinsics, director.override.limits
        n = len(env.possible_agents)
        yaw_deg = math.degrees(limits.max_yaw_rate_rad_s)
        gimbal_deg = math.degrees(limits.max_gimbal_pitch_rate_rad_s)
        first = env.shot(env.possible_agents[0])
        target = first.framing[0] if first.framing else None
        self._sliders = {
            "drone": client.addUserDebugParameter("drone", 0, max(n - 1, 0), 0),
            "yaw": client.addUserDebugParameter("override yaw deg/s", -yaw_deg, yaw_deg, 0),
            "gimbal": client.addUserDebugParameter(
                "override gimbal deg/s", -gimbal_deg, gimbal_deg, 0
            ),
            "beta": client.addUserDebugParameter("beta", 0, 2, first.beta),
            "u": client.addUserDebugParameter("target u px", 0, k.width_px,
                                              target.pixel[0] if target else k.cx),
            "v": client.addUserDebugParameter("target v px", 0, k.height_px,
                                              target.pixel[1] if target else k.cy),
            "distance": client.addUserDebugParameter(
                "target distance m", 1, 15, target.distance_m if target else 5.0
            ),
        }
        self._last = self.values()
        self._held: set[int] = set()
        """Keys whose press a poll saw and whose release it has not seen yet."""
        self._frame_the_set()

    def _frame_the_set(self) -> None:
        """No buffer previews; the GUI camera looks as the overview camera does."""
        from cinema_env.overlays import actor_positions, overview_view_of

        pb, client, env = self._pb, self._client, self.director.env
        for preview in (pb.COV_ENABLE_RGB_BUFFER_PREVIEW, pb.COV_ENABLE_DEPTH_BUFFER_PREVIEW,
                        pb.COV_ENABLE_SEGMENTATION_MARK_PREVIEW):
            client.configureDebugVisualizer(preview, 0)
        drones = env.world.drone_states()[:, :3]
        actors = actor_positions(env.world)
        view = overview_view_of(drones, actors, 2, 2)
        target = np.vstack([drones, actors]).mean(axis=0)
        forward = np.asarray(view.rotation)[2]
        # PyBullet's camera yaw 0 looks along +y (world ENU), so yaw = heading - 90 deg.
        heading_deg = math.degrees(math.atan2(forward[1], forward[0]))
        client.resetDebugVisualizerCamera(
            float(np.linalg.norm(np.asarray(view.position) - target)), heading_deg - 90.0,
            math.degrees(math.asin(float(forward[2]))), target.tolist(),
        )

    def values(self) -> dict[str, float]:
        """Every slider's value now: drone, yaw, gimbal (deg/s), beta, u, v (px), distance (m)."""
        return {name: self._client.readUserDebugParameter(uid)
                for name, uid in self._sliders.items()}

    def poll(self) -> None:
        """Read sliders and keys once (call every control step) and apply what changed."""
        d = self.director
        values = self.values()
        changed = {name for name, value in values.items() if value != self._last[name]}
        self._last = values
        agent = d.env.possible_agents[int(round(values["drone"]))]
        if changed & {"drone", "yaw", "gimbal"}:
            d.override.command(
                agent, math.radians(values["yaw"]), math.radians(values["gimbal"])
            )
        if "beta" in changed:
            d.set_beta(agent, values["beta"])
        framing = d.env.shot(agent).framing
        if framing and changed & {"u", "v"}:
            d.set_target_pixel(agent, framing[0].subject, (values["u"], values["v"]))
        if framing and "distance" in changed:
            d.set_target_distance(agent, framing[0].subject, values["distance"])
        keys = self._client.getKeyboardEvents()
        if self._pressed(keys, "f"):
            n_subjects = len(d.env.scenario.actors)
            current = framing[0].subject if framing else -1
            d.focus(agent, (current + 1) % n_subjects)
        if self._pressed(keys, " "):
            d.override.release()

    def _pressed(self, keys: dict[int, int], key: str) -> bool:
        """Whether `key` was pressed since the last poll. PyBullet keeps one state per key, so
        a tap shorter than a poll period shows only as released: that counts as a press too,
        unless the press itself was seen at an earlier poll."""
        pb, code = self._pb, ord(key)
        state = keys.get(code, 0)
        triggered = bool(state & pb.KEY_WAS_TRIGGERED)
        released = bool(state & pb.KEY_WAS_RELEASED)
        pressed = triggered or (released and code not in self._held)
        if triggered and not released:
            self._held.add(code)
        elif released:
            self._held.discard(code)
        return pressed
