"""The native-code cache: per-user and private, never loading what another user could plant.

Each test builds a tiny real C library through `compiled_library` into a cache folder of its
own (`CINEMA_ENV_NATIVE_CACHE` or `XDG_CACHE_HOME`), then plants a different library (whose
load-time constructor would write a marker file) where the cache would look, and checks that
the planted one is never loaded: the real code is built again in a private folder.
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from cinema_env.native_cache import NATIVE_CACHE_ENV, default_folder
from cinema_env.symbolic import SHARED_LIBRARY_FLAGS, compiled_library, open_library

REAL_SOURCE = "int cinema_probe(void) { return 42; }\n"
PLANTED_SOURCE = """
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen(getenv("CINEMA_PLANT_MARKER"), "w");
    if (f) { fputs("planted code ran", f); fclose(f); }
}
int cinema_probe(void) { return 666; }
"""
OTHER_UID = 65534
"""nobody"""
needs_compiler = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")


def _build() -> Path | None:
    return compiled_library(
        "probe", {"probe.c": REAL_SOURCE}, "probe.c", ("-O1", *SHARED_LIBRARY_FLAGS)
    )


def _probe(path: Path | None) -> int:
    library = open_library(path, {"cinema_probe": (ctypes.c_int, [])})
    assert library is not None
    return int(library.cinema_probe())


def _plant(path: Path, tmp_path: Path) -> None:
    """Replace the library at `path` by the planted one."""
    source = tmp_path / "planted.c"
    source.write_text(PLANTED_SOURCE)
    path.unlink(missing_ok=True)
    subprocess.run(["cc", *SHARED_LIBRARY_FLAGS, "-o", str(path), str(source)], check=True)


@pytest.fixture
def marker(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "marker"
    monkeypatch.setenv("CINEMA_PLANT_MARKER", str(path))
    return path


@needs_compiler
def test_default_folder_is_the_users_cache_home_created_private(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(NATIVE_CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_folder() == tmp_path / "xdg" / "cinema_env"
    path = _build()
    assert path is not None and path.parent == tmp_path / "xdg" / "cinema_env"
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert path.stat().st_uid == os.getuid() and not path.stat().st_mode & 0o022
    assert _probe(path) == 42
    assert _build() == path, "built once, then reused"


@needs_compiler
def test_the_folder_setting_and_off_still_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(NATIVE_CACHE_ENV, str(tmp_path / "mine"))
    path = _build()
    assert path is not None and path.parent == tmp_path / "mine" and _probe(path) == 42
    monkeypatch.setenv(NATIVE_CACHE_ENV, "off")
    assert _build() is None


ROOT_ONLY = pytest.mark.skipif(os.getuid() != 0, reason="giving files to another user")
PLANTS = [
    pytest.param("group_writable", "it is writable by group or others", id="group-writable"),
    pytest.param("symlink", "it is a symbolic link", id="symlink"),
    pytest.param("other_owner", f"owned by user id {OTHER_UID}", id="other-owner",
                 marks=ROOT_ONLY),
    # The old predictable /tmp/cinema_env-<uid> attack: another user made the folder first.
    pytest.param("other_folder", "refusing the native-code cache folder", id="other-folder",
                 marks=ROOT_ONLY),
]


@needs_compiler
@pytest.mark.parametrize(("how", "warning"), PLANTS)
def test_a_planted_library_is_refused_and_the_real_one_built_privately(
    how: str, warning: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, marker: Path,
    caplog: pytest.LogCaptureFixture,
) -> None:
    folder = tmp_path / "cache"
    monkeypatch.setenv(NATIVE_CACHE_ENV, str(folder))
    cached = _build()
    assert cached is not None
    if how == "symlink":
        elsewhere = tmp_path / "elsewhere.so"
        _plant(elsewhere, tmp_path)
        cached.unlink()
        cached.symlink_to(elsewhere)
    else:
        _plant(cached, tmp_path)
    if how == "group_writable":
        cached.chmod(0o777)
    for path in {"other_owner": [cached], "other_folder": [folder, cached]}.get(how, []):
        os.chown(path, OTHER_UID, OTHER_UID)
    with caplog.at_level(logging.WARNING, logger="cinema_env.native_cache"):
        path = _build()
    assert path is not None and path.parent != folder
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    assert _probe(path) == 42
    assert not marker.exists(), "the planted library was never loaded"
    assert warning in caplog.text


def test_without_a_compiler_one_warning_says_what_it_costs(tmp_path: Path) -> None:
    """A process with no compiler: the env and the MPCC run (the Python and CasADi
    virtual-machine paths), and exactly one warning names the cost and the fix."""
    script = (
        "import numpy as np, cinema_env\n"
        "from controllers.mpcc import MPCCPolicy\n"
        "env = cinema_env.parallel_env('dolly')\n"
        "observations, _ = env.reset(seed=0)\n"
        "policy = MPCCPolicy(env.scenario, horizon=5, solve_budget_s=float('inf'))\n"
        "for _ in range(3):\n"
        "    observations, *_ = env.step(policy.act(observations))\n"
        "print('ran', policy.fallback_counts['drone_0']['none'])\n"
    )
    environment = {
        **os.environ, "CC": str(tmp_path / "no-cc"), "CXX": str(tmp_path / "no-cxx"),
        NATIVE_CACHE_ENV: str(tmp_path / "cache"),
    }
    done = subprocess.run(
        [sys.executable, "-c", script], env=environment, capture_output=True, text=True,
        timeout=600, cwd=Path(__file__).parents[1],
    )
    assert done.returncode == 0, done.stderr
    assert "ran 3" in done.stdout
    warnings = [line for line in done.stderr.splitlines() if "compiled code is unavailable" in line]
    assert len(warnings) == 1, done.stderr
    assert "5-6 times slower" in warnings[0] and "compiler" in warnings[0]
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())
