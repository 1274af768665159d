"""One-way layers: `cinema_env` (simulation, env, shot files) imports neither `controllers` nor
`scenarios`; `controllers` (policies) does not import `scenarios` (library runners, suite, CLI).

Every module of the three packages is parsed (ast, not imported) and every import is checked,
at any depth: module level, inside functions, under ``if TYPE_CHECKING:``, relative imports
resolved against the module's package, and ``importlib.import_module("...")`` /
``__import__("...")`` calls with a literal name.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("cinema_env", "controllers", "scenarios")
"""Lowest first: a package may import those at its own position or below."""


def imported_names(source: str, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in `source`, the module named `module`
    (`is_package`: the source is that package's ``__init__.py``)."""
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[: len(parts) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
        elif isinstance(node, ast.Call) and node.args and _is_dynamic_import(node.func):
            first = node.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                found.append((node.lineno, first.value))
    return sorted(found)


def _is_dynamic_import(func: ast.expr) -> bool:
    if isinstance(func, ast.Name):
        return func.id in {"__import__", "import_module"}
    return isinstance(func, ast.Attribute) and func.attr == "import_module"


def layer_violations(module: str, imports: list[tuple[int, str]]) -> list[str]:
    """``module:line imports name`` for every import of a layer above `module`'s."""
    own = LAYERS.index(module.split(".")[0])
    return [
        f"{module}:{line} imports {name} (layer {name.split('.')[0]!r} is above "
        f"{LAYERS[own]!r})"
        for line, name in imports
        if name.split(".")[0] in LAYERS and LAYERS.index(name.split(".")[0]) > own
    ]


def _modules() -> list[tuple[str, Path]]:
    modules = []
    for layer in LAYERS:
        for path in sorted((ROOT / layer).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules.append((".".join(parts), path))
    return modules


MODULES = _modules()


def test_the_walk_finds_every_package_module() -> None:
    names = {name for name, _ in MODULES}
    assert {"cinema_env.env", "cinema_env.shotfile.loader", "controllers.mpcc",
            "scenarios.cli", "scenarios.bench_mpcc_runs"} <= names
    assert len(names) == sum(len(list((ROOT / layer).rglob("*.py"))) for layer in LAYERS)


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[name for name, _ in MODULES])
def test_no_module_imports_a_layer_above_its_own(module: str, path: Path) -> None:
    imports = imported_names(path.read_text(encoding="utf-8"), module,
                             is_package=path.name == "__init__.py")
    assert layer_violations(module, imports) == []


def test_the_checker_names_the_module_and_the_import_of_each_violation() -> None:
    source = "\n".join([
        "import numpy",
        "from cinema_env.scene import Scenario",
        "from typing import TYPE_CHECKING",
        "if TYPE_CHECKING:",
        "    from scenarios.suite import run_suite",
        "def f():",
        "    import controllers.mpcc",
        "    return importlib.import_module('scenarios.cli')",
        "from .. import heuristic",
    ])
    imports = imported_names(source, "cinema_env.sim.world")
    assert (9, "cinema_env") in imports  # ``from ..`` in cinema_env.sim.world: cinema_env
    assert layer_violations("cinema_env.sim.world", imports) == [
        "cinema_env.sim.world:5 imports scenarios.suite (layer 'scenarios' is above "
        "'cinema_env')",
        "cinema_env.sim.world:7 imports controllers.mpcc (layer 'controllers' is above "
        "'cinema_env')",
        "cinema_env.sim.world:8 imports scenarios.cli (layer 'scenarios' is above "
        "'cinema_env')",
    ]
    assert layer_violations("controllers.rl", imported_names(source, "controllers.rl")) == [
        "controllers.rl:5 imports scenarios.suite (layer 'scenarios' is above 'controllers')",
        "controllers.rl:8 imports scenarios.cli (layer 'scenarios' is above 'controllers')",
    ]
    assert layer_violations("scenarios.x", imported_names(source, "scenarios.x")) == []


def test_relative_imports_resolve_against_the_package() -> None:
    assert imported_names("from . import limits", "cinema_env.shotfile",
                          is_package=True) == [(1, "cinema_env.shotfile")]
    assert imported_names("from .loader import load", "cinema_env.shotfile.schema") == [
        (1, "cinema_env.shotfile.loader")
    ]


_WITHOUT_UPPER_LAYERS = """
import importlib.abc
import sys


class Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"controllers", "scenarios"}:
            raise ImportError(f"layer test: {name} must not be imported")
        return None


sys.meta_path.insert(0, Refuse())
import gymnasium

import cinema_env
from cinema_env.shotfile import names

env = cinema_env.parallel_env("dolly")
observations, _ = env.reset(seed=0)
env.step({agent: env.action_space(agent).sample() * 0 for agent in env.agents})
env.close()
single = gymnasium.make(cinema_env.SINGLE_DRONE_ID)
single.reset(seed=0)
single.close()
print(len(names()), sorted(observations))
"""


def test_the_env_runs_library_shots_with_the_upper_layers_unimportable() -> None:
    """At run time too (not only in the source): a library shot by name, the default shot of
    the Gymnasium env and one step, with any import of `controllers` or `scenarios` refused."""
    done = subprocess.run([sys.executable, "-c", _WITHOUT_UPPER_LAYERS], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    count, agents = done.stdout.split(" ", 1)
    assert int(count) == len(list((ROOT / "cinema_env" / "shotfile" / "library").glob("*.yaml")))
    assert agents.strip() == "['drone_0']"
