"""Optional extras: every third-party import is declared, a missing extra is named in one line
(exit 2), and Gymnasium's RecordVideo works with the `viz` extra."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import gymnasium
import pytest

import cinema_env
from scenarios.cli_options import EXTRA_OF_MODULE, MissingExtraError, missing_extra

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cinema_env", "controllers", "scenarios")
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
TRANSITIVE = {"pydantic_core": "pydantic", "pybullet_utils": "pybullet"}
"""Modules imported from a declared distribution's own dependency or sibling module."""


def _name(requirement: str) -> str:
    return re.split(r"[\s<>=!~;\[]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def _third_party_imports() -> dict[str, str]:
    """Top-level module -> a file importing it, over the three packages' sources."""
    found: dict[str, str] = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    modules = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    modules = [node.module]
                else:
                    continue
                for module in modules:
                    top = module.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in PACKAGES:
                        found.setdefault(top, str(path.relative_to(ROOT)))
    return found


def test_every_third_party_import_is_declared() -> None:
    core = {_name(r) for r in PROJECT["dependencies"]}
    extras = {name: {_name(r) for r in reqs}
              for name, reqs in PROJECT["optional-dependencies"].items()}
    distributions = importlib.metadata.packages_distributions()
    undeclared = []
    for module, where in sorted(_third_party_imports().items()):
        if module in TRANSITIVE:
            assert _name(TRANSITIVE[module]) in core
            continue
        dists = {_name(d) for d in distributions.get(module, [])}
        if module in EXTRA_OF_MODULE:
            dist, extra = EXTRA_OF_MODULE[module]
            if _name(dist) not in extras.get(extra, set()):
                undeclared.append(f"{module} ({where}): not in extra {extra}")
        elif not dists & core:
            undeclared.append(f"{module} ({where}): not a core dependency")
    assert not undeclared


def test_the_cli_names_every_extra_truthfully() -> None:
    """Every module the CLI maps to an extra is a requirement of that extra, and every extra
    (but dev's) has one, so a missing extra can always be named."""
    extras = {name: {_name(r) for r in reqs}
              for name, reqs in PROJECT["optional-dependencies"].items()}
    for module, (dist, extra) in EXTRA_OF_MODULE.items():
        assert _name(dist) in extras[extra], (module, dist, extra)
    named = {extra for _, extra in EXTRA_OF_MODULE.values()}
    assert named == set(extras) - {"dev"}


def test_missing_extra_maps_submodules_and_ignores_other_import_errors() -> None:
    error = missing_extra(ModuleNotFoundError("No module", name="matplotlib.pyplot"))
    assert isinstance(error, MissingExtraError)
    assert str(error).endswith('pip install "cinema-env[viz]"')
    assert missing_extra(ModuleNotFoundError("No module", name="not_an_extra")) is None
    assert missing_extra(ImportError("cannot import name x")) is None


def _run_without(module: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """``cinema argv`` in a fresh process where `module` cannot be imported."""
    script = (
        f"import sys\nsys.modules[{module!r}] = None\n"
        "from scenarios.cli import main\n"
        f"sys.exit(main({argv!r}))\n"
    )
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=cwd, timeout=300, check=False)


MISSING = [
    ("matplotlib", ["bench", "--scenarios", "dolly", "--policies", "hover", "--seeds", "1",
                    "--max-steps", "2", "--out", "bench"], "viz"),
    ("ray", ["bench", "--scenarios", "dolly", "--policies", "hover", "--seeds", "1",
             "--executor", "ray", "--out", "bench"], "ray"),
    ("imageio_ffmpeg", ["run", "dolly", "--policy", "hover", "--video", "v.mp4"], "viz"),
    ("rerun", ["run", "dolly", "--policy", "hover", "--record", "r.rrd"], "viz"),
    ("matplotlib", ["run", "dolly", "--policy", "hover", "--report", "r.png"], "viz"),
    ("torch", ["run", "dolly", "--policy", "rl:checkpoints/ppo_single"], "rl"),
    ("stable_baselines3", ["bench", "--policies", "rl:checkpoints/ppo_single"], "rl"),
    ("torch", ["train", "ppo", "--out", "t", "--steps", "8"], "rl"),
    ("matplotlib", ["bench-mpcc", "--drones", "1", "--steps", "1", "--plot", "p.png"], "viz"),
    ("pymavlink", ["fly", "dolly", "--mavlink-port", "14540"], "hardware"),
    ("imageio_ffmpeg", ["demo", "--out", "demo"], "viz"),
]


@pytest.mark.parametrize(("module", "argv", "extra"), MISSING,
                         ids=[f"{m}-{a[0]}" for m, a, _ in MISSING])
def test_a_missing_extra_is_named_in_one_line_before_any_work(
    module: str, argv: list[str], extra: str, tmp_path: Path
) -> None:
    done = _run_without(module, argv, tmp_path)
    lines = [line for line in done.stderr.splitlines()
             if not line.startswith("pybullet build time:")]
    assert done.returncode == 2, done.stderr
    assert lines == [lines[0]] and lines[0].startswith(f"cinema {argv[0]}: ")
    assert lines[0].endswith(f'pip install "cinema-env[{extra}]"')
    assert not any(tmp_path.iterdir()), "the command did work before it stopped"


def test_fly_help_needs_no_pymavlink(tmp_path: Path) -> None:
    done = _run_without("pymavlink", ["fly", "--help"], tmp_path)
    assert done.returncode == 0 and "--mavlink-port" in done.stdout


def test_the_fly_flavors_are_the_links_flavors() -> None:
    from cinema_env.hardware.autopilot import FLAVORS
    from scenarios.fly import FLAVOR_NAMES

    assert set(FLAVOR_NAMES) == set(FLAVORS)


def test_the_pybullet_pin_is_the_release_the_tick_plugin_loads_on() -> None:
    from cinema_env.sim.tick_plugin import SUPPORTED_PYBULLET

    assert f"pybullet=={SUPPORTED_PYBULLET}" in PROJECT["dependencies"]
    assert importlib.metadata.version("pybullet") == SUPPORTED_PYBULLET


def test_record_video_writes_the_episode(tmp_path: Path) -> None:
    """Gymnasium's RecordVideo (MoviePy, from the viz extra) on the single-drone env."""
    import dataclasses

    from gymnasium.wrappers import RecordVideo

    from cinema_env.shotfile import load

    scenario = dataclasses.replace(load("dolly"), duration_s=0.5)
    env = gymnasium.make(cinema_env.SINGLE_DRONE_ID, scenario=scenario,
                         render_mode="rgb_array", render_width_px=64)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True,
                      disable_logger=True)
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert steps == 15 and len(videos) == 1 and videos[0].stat().st_size > 1000
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(videos[0]))
    meta = next(reader)
    assert meta["fps"] == 30.0 and sum(1 for _ in reader) == steps + 1  # reset frame + steps
