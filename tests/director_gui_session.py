"""Drive the director's PyBullet GUI with real X input events; run by tests/test_director_gui.py.

    DISPLAY=:N python -m tests.director_gui_session OUT.png

Needs an X server on ``DISPLAY`` with no window manager (Xvfb), so PyBullet's window sits at
(0, 0), and ``xdotool``. The house shot, heuristic policy, `GuiControls`; xdotool drags the
override-yaw and beta sliders and presses ``f`` and ``space`` while the loop polls the GUI.
Prints one JSON line with what the director saw, and saves a screenshot of the window.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np
from PIL import ImageGrab

from cinema_env.director import Director
from cinema_env.director_gui import GuiControls
from cinema_env.env import CinemaParallelEnv
from scenarios.policies import make_policy

WINDOW_PX = (1024, 768)
"""PyBullet's GUI window (width, height)."""
SLIDER_X_PX = (795, 985)
"""The x range of a slider's track in the Params panel (PyBullet 3.2.7's layout)."""
SLIDER_ROW_Y_PX = {"drone": 105, "yaw": 149, "gimbal": 193, "beta": 237}
"""The y of each slider's track: the order `GuiControls` adds them, one row per 44 px."""
VIEW_PX = (500, 500)
"""A point in the 3-D view: with the pointer there, the window takes key presses."""


def xdotool(*args: str) -> None:
    subprocess.run(["xdotool", *args], check=True, timeout=10)


def drag(slider: str, from_fraction: float, to_fraction: float) -> None:
    """Drag `slider`'s handle from one fraction of its track to another."""
    y = str(SLIDER_ROW_Y_PX[slider])
    x0, x1 = (round(SLIDER_X_PX[0] + f * (SLIDER_X_PX[1] - SLIDER_X_PX[0]))
              for f in (from_fraction, to_fraction))
    xdotool("mousemove", str(x0), y, "mousedown", "1")
    xdotool("mousemove", str((x0 + x1) // 2), y, "mousemove", str(x1), y, "mouseup", "1")


def main(screenshot: str) -> int:
    env = CinemaParallelEnv("house", render_mode="human")
    director = Director(env, make_policy("heuristic", env.scenario))
    observations, _ = director.reset(seed=0)
    gui = GuiControls(director)

    def run_until(done: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        nonlocal observations
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            gui.poll()
            observations, *_ = director.step(observations)
            if done():
                return True
            time.sleep(0.02)
        return False

    def tap(key: str) -> None:
        """A quick key press with the pointer over the 3-D view (no poll sees it held)."""
        xdotool("mousemove", *map(str, VIEW_PX))
        xdotool("keydown", key)
        time.sleep(0.1)
        xdotool("keyup", key)

    def hold(key: str) -> None:
        """A press held for a few control steps, as an operator's would be."""
        xdotool("mousemove", *map(str, VIEW_PX))
        xdotool("keydown", key)
        run_until(lambda: False, 0.3)
        xdotool("keyup", key)

    run_until(lambda: False, 0.5)  # the window is up and drawn
    result: dict[str, object] = {"connection": env.world.client.getConnectionInfo()}
    stick = director.override.stick

    drag("yaw", 0.5, 0.85)
    result["yaw_moved"] = run_until(lambda: stick("drone_0")[0] != 0.0)
    result["yaw_slider_deg_s"] = gui.values()["yaw"]
    result["yaw_stick_rad_s"] = float(stick("drone_0")[0])

    drag("beta", 0.0, 0.5)
    result["beta_moved"] = run_until(lambda: env.shot("drone_0").beta != 0.0)
    result["beta_slider"] = gui.values()["beta"]
    result["beta"] = env.shot("drone_0").beta

    result["subjects_before_f"] = [t.subject for t in env.shot("drone_0").framing]
    hold("f")
    result["f_refocused"] = run_until(lambda: env.shot("drone_0").framing[0].subject != 0)
    result["subjects_after_f"] = [t.subject for t in env.shot("drone_0").framing]

    tap("space")
    result["space_released"] = run_until(lambda: not np.any(stick("drone_0")))
    result["stick_after_space"] = stick("drone_0").tolist()
    run_until(lambda: False, 0.5)
    ImageGrab.grab(bbox=(0, 0, *WINDOW_PX), xdisplay=os.environ["DISPLAY"]).save(screenshot)
    result["finite_states"] = bool(np.all(np.isfinite(env.world.drone_states())))
    env.close()
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
