"""Where compiled libraries live, and which of them may be loaded.

Compiled code (the env's step kernel, the physics tick plugin, theta*'s search and CasADi's
generated C) is built once per machine into a per-user cache folder and loaded from there:
``$CINEMA_ENV_NATIVE_CACHE`` where it names a folder, else ``$XDG_CACHE_HOME/cinema_env`` or
``~/.cache/cinema_env``; ``CINEMA_ENV_NATIVE_CACHE=off`` builds nothing (the Python and CasADi
virtual-machine paths run instead).

A library is native code run in this process, so nothing another user could have written is
loaded: the folder is created private (0700), and a folder or library that is not owned by
this user, is writable by group or others, or is a symbolic link to such a thing is refused
with one warning; the code is then built in a private temporary folder of this process
(removed at exit) instead. `warn_unavailable` logs once per process, as a warning, that the
compiled paths are not available (no compiler, or a failed build) and what that costs.
"""

from __future__ import annotations

import atexit
import functools
import logging
import os
import shutil
import stat
import tempfile
from pathlib import Path

_LOG = logging.getLogger(__name__)

NATIVE_CACHE_ENV = "CINEMA_ENV_NATIVE_CACHE"
"""Environment variable naming the folder of compiled libraries (default: a per-user cache
folder, see the module docstring); "off" builds and loads none."""
SLOWER_WITHOUT_COMPILER = (
    "the env steps about 5-6 times slower and each MPCC (RTI) solve takes about 0.4 ms more"
)
"""What the pure-Python and CasADi virtual-machine paths cost (the README's Speed section)."""


def native_code_enabled() -> bool:
    """False where `NATIVE_CACHE_ENV` is "off"."""
    return os.environ.get(NATIVE_CACHE_ENV, "") != "off"


def default_folder() -> Path:
    """``$XDG_CACHE_HOME/cinema_env`` (an absolute XDG_CACHE_HOME) or ``~/.cache/cinema_env``."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "cinema_env"


def library_location(file_name: str) -> tuple[Path, bool]:
    """Where library `file_name` is loaded from or built to, and whether a trusted build is
    already there: the cache folder, or, where the folder or the file there is refused, this
    process's private folder."""
    folder = cache_folder()
    path = folder / file_name
    if not _exists(path):
        return path, False
    problem = untrusted(path, want_folder=False)
    if problem is None:
        return path, True
    _warn_once(f"refusing to load {path}: {problem}; building it in a private temporary "
               "folder for this process instead")
    private = _private_folder() / file_name
    return private, _exists(private) and untrusted(private, want_folder=False) is None


def cache_folder() -> Path:
    """The checked cache folder (created 0700 where missing), or the private folder of this
    process where it cannot be used."""
    setting = os.environ.get(NATIVE_CACHE_ENV, "")
    try:
        folder = Path(setting).expanduser() if setting else default_folder()
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except (OSError, RuntimeError, KeyError) as error:  # no home folder, read-only, ...
        _warn_once(f"cannot use the native-code cache folder ({error}); building compiled "
                   "code in a private temporary folder for this process instead")
        return _private_folder()
    problem = untrusted(folder, want_folder=True)
    if problem is not None:
        _warn_once(f"refusing the native-code cache folder {folder}: {problem}; building "
                   f"compiled code in a private temporary folder for this process instead "
                   f"(set {NATIVE_CACHE_ENV} to a folder only you can write)")
        return _private_folder()
    return folder


def untrusted(path: Path, want_folder: bool) -> str | None:
    """Why `path` (a folder, or a library file) must not be used, or None: it (or, for a
    symbolic link, the link itself) is not owned by this user, is writable by group or
    others, or is not a folder / regular file. A library may not be a link at all."""
    try:
        link, target = os.lstat(path), os.stat(path)
    except OSError as error:
        return f"cannot inspect it ({error.strerror})"
    uid = os.getuid()
    if stat.S_ISLNK(link.st_mode):
        if not want_folder:
            return "it is a symbolic link"
        if link.st_uid != uid:
            return f"it is a symbolic link owned by user id {link.st_uid}, not you ({uid})"
    if target.st_uid != uid:
        return f"it is owned by user id {target.st_uid}, not you ({uid})"
    if target.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"it is writable by group or others (mode {stat.filemode(target.st_mode)})"
    is_right_kind = stat.S_ISDIR(target.st_mode) if want_folder else stat.S_ISREG(target.st_mode)
    if not is_right_kind:
        return "it is not a folder" if want_folder else "it is not a regular file"
    return None


def make_private(path: Path) -> None:
    """Give a freshly built library mode 0700 (whatever the umask), so that it passes
    `untrusted` when it is loaded again."""
    os.chmod(path, stat.S_IRWXU)


def warn_unavailable(reason: str) -> None:
    """One warning per process (the first call's) that the compiled paths are unavailable
    (`reason`), what it costs and how to fix it."""
    if _WARNED_UNAVAILABLE:
        return
    _WARNED_UNAVAILABLE.append(reason)
    _LOG.warning(
        "cinema_env's compiled code is unavailable (%s): it runs in Python and CasADi's "
        "virtual machine instead, so %s. Install a C and C++ compiler (for example "
        "`apt install build-essential`) or point CC and CXX at one; %s=off silences this.",
        reason, SLOWER_WITHOUT_COMPILER, NATIVE_CACHE_ENV,
    )


_WARNED_UNAVAILABLE: list[str] = []
"""The reason of the one warning given, once given."""


@functools.cache
def _warn_once(message: str) -> None:
    _LOG.warning("cinema_env: %s", message)


@functools.cache
def _private_folder() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="cinema_env-native-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def _exists(path: Path) -> bool:
    return os.path.lexists(path)
