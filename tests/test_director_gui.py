"""The director's PyBullet GUI (sliders and keys) under Xvfb, driven by real X input events.

Needs Xvfb and xdotool (Debian: ``apt-get install xvfb xdotool``; .ci/run installs them) and
is skipped only where they are absent. The session runs in its own process
(tests/director_gui_session.py): PyBullet allows one GUI per process.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from PIL import Image

XVFB, XDOTOOL = shutil.which("Xvfb"), shutil.which("xdotool")
pytestmark = pytest.mark.skipif(
    XVFB is None or XDOTOOL is None,
    reason="needs Xvfb and xdotool (apt-get install xvfb xdotool; .ci/run installs them)",
)
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def display() -> Iterator[str]:
    """A fresh Xvfb server on a free display number (Xvfb picks it: -displayfd)."""
    assert XVFB is not None
    server = subprocess.Popen(
        [XVFB, "-displayfd", "1", "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )
    try:
        line = server.stdout.readline() if server.stdout else ""
        assert line.strip().isdigit(), f"Xvfb did not report a display: {line!r}"
        yield f":{line.strip()}"
    finally:
        server.terminate()
        server.wait(timeout=20)


def test_gui_sliders_and_keys_direct_the_shot(display: str, tmp_path: Path) -> None:
    screenshot = tmp_path / "director_gui.png"
    done = subprocess.run(
        [sys.executable, "-m", "tests.director_gui_session", str(screenshot)],
        cwd=ROOT, env={**os.environ, "DISPLAY": display}, capture_output=True, text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["connection"]["connectionMethod"] == 1  # pybullet.GUI: a real window
    # The yaw slider (range +-45 deg/s, starts at 0) dragged from the middle to 85 % of its
    # track: about +0.7 x 45 deg/s, applied to the selected drone (drone_0) in rad/s.
    assert result["yaw_moved"]
    assert 20.0 < result["yaw_slider_deg_s"] <= 45.0
    assert result["yaw_stick_rad_s"] == pytest.approx(math.radians(result["yaw_slider_deg_s"]))
    # The beta slider (0 .. 2, starts at drone_0's beta 0) dragged to the middle: about 1.
    assert result["beta_moved"]
    assert result["beta"] == pytest.approx(result["beta_slider"])
    assert 0.7 < result["beta"] < 1.3
    # `f` moves drone_0's framing from subject 0 to the house shot's other actor.
    assert result["subjects_before_f"] == [0] and result["subjects_after_f"] == [1]
    assert result["f_refocused"]
    # A quick tap of space (no poll sees the key held) still releases the override stick.
    assert result["space_released"] and result["stick_after_space"] == [0.0, 0.0]
    assert result["finite_states"]
    with Image.open(screenshot) as image:
        assert image.size == (1024, 768)
        colours = image.convert("RGB").getcolors(maxcolors=1 << 20)
        assert colours is not None and len(colours) > 100  # a drawn window, not a blank one
