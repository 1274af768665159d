"""The ``cinema`` command line: one style across subcommands, fast help, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from scenarios.cli import SUBCOMMANDS, main, summary

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "pybullet", "casadi", "torch", "matplotlib", "pymavlink")
PYBULLET_BANNER = "pybullet build time:"
"""PyBullet prints this line on stderr when it is first imported in a process."""


def run_cli(argv: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``cinema argv`` in this process."""
    try:
        code = main(argv)
    except SystemExit as exit_info:
        code = int(exit_info.code or 0)
    out, err = capfd.readouterr()
    err = "".join(line for line in err.splitlines(keepends=True)
                  if not line.startswith(PYBULLET_BANNER))
    return code, out, err


@pytest.mark.parametrize("command", sorted(SUBCOMMANDS))
def test_help_is_served_without_heavy_imports(command: str) -> None:
    """``cinema SUB --help`` parses without numpy, PyBullet, CasADi or torch (a fresh process:
    measured by what it imported, not by a clock)."""
    script = (
        "import sys\nfrom scenarios.cli import main\n"
        f"try:\n    main([{command!r}, '--help'])\nexcept SystemExit as e:\n"
        "    assert not e.code, e.code\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=ROOT, timeout=120, check=True)
    assert done.stderr.strip().splitlines()[-1] == "[]"
    assert summary(SUBCOMMANDS[command]) in " ".join(done.stdout.split())


def test_top_level_help_lists_every_subcommand_with_its_description(
    capfd: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = run_cli(["--help"], capfd)
    assert code == 0
    flat = " ".join(out.split())
    for name, module in SUBCOMMANDS.items():
        line = summary(module)
        assert line and f"{name} {line}" in flat


def test_version(capfd: pytest.CaptureFixture[str]) -> None:
    import importlib.metadata

    code, out, _ = run_cli(["--version"], capfd)
    assert code == 0 and out.strip() == f"cinema-env {importlib.metadata.version('cinema-env')}"


def test_defaults_are_shown_in_help(capfd: pytest.CaptureFixture[str]) -> None:
    _, out, _ = run_cli(["bench-mpcc", "--help"], capfd)
    flat = " ".join(out.split())
    assert "(default: 1,2,3,4,6,8)" in flat and "(default: rti,fatrop,ipopt)" in flat
    assert "(default: 300)" in flat and "(default: sequential)" in flat


def _untrusted_checkpoint(tmp_path: Path) -> str:
    (tmp_path / "run").mkdir()
    return f"rl:{tmp_path / 'run'}"


BAD_ARGUMENTS = [
    (["bench", "--seeds", "0"], "--seeds"),
    (["bench", "--seeds", "-2"], "--seeds"),
    (["bench", "--workers", "-1"], "--workers"),
    (["bench", "--solve-budget-ms", "0"], "--solve-budget-ms"),
    (["bench", "--solve-budget-ms", "soon"], "--solve-budget-ms"),
    (["bench", "--scenarios", "dolly,"], "--scenarios"),
    (["bench", "--scenarios", "dolly", "--policies", "rl:no/such/run"], "does not exist"),
    (["bench", "--scenarios", "nosuch"], "nosuch"),
    (["bench", "--scenarios", "generated:5-2:1"], "generated:5-2:1"),
    (["train", "ppo", "--scenario", "nosuch", "--out", "{tmp}/t"], "nosuch"),
    (["train", "ppo", "--steps", "0", "--out", "{tmp}/t"], "--steps"),
    (["bench-mpcc", "--drones", "9"], "--drones"),
    (["bench-mpcc", "--drones", "1 2"], "--drones"),
    (["bench-mpcc", "--solvers", "rti,nope"], "--solvers"),
    (["bench-env", "--drones", "0"], "--drones"),
    (["fly", "dolly"], "--mavlink-port"),
    (["fly", "nosuch", "--mavlink-port", "14540"], "nosuch"),
    (["fly", "house", "--mavlink-port", "14540"], "--mavlink-port"),
    (["run", "dolly", "--max-steps", "0"], "--max-steps"),
    (["run", "dolly", "--policy", "nope"], "unknown policy 'nope'"),
    (["run", "dolly", "--policy", "rl:no/such/run"], "does not exist"),
    (["run", "dolly", "--policy", "{untrusted}"], "--trusted"),
    (["run", "dolly", "--policy", "{untrusted}", "--trusted"], "incomplete"),
    (["demo", "--width", "3"], "--width"),
]


@pytest.mark.parametrize(
    ("argv", "named"), BAD_ARGUMENTS, ids=[" ".join(a) for a, _ in BAD_ARGUMENTS]
)
def test_bad_arguments_give_one_line_naming_them_and_exit_2(
    argv: list[str], named: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    untrusted = _untrusted_checkpoint(tmp_path)
    argv = [a.format(tmp=tmp_path, untrusted=untrusted) for a in argv]
    code, out, err = run_cli(argv, capfd)
    assert code == 2
    assert "Traceback" not in err and out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"cinema {argv[0]}: ") and named in err


def test_missing_and_untrusted_checkpoints_are_told_apart(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    _, _, missing = run_cli(["run", "dolly", "--policy", "rl:no/such/run"], capfd)
    _, _, untrusted = run_cli(["run", "dolly", "--policy", _untrusted_checkpoint(tmp_path)],
                              capfd)
    assert "does not exist" in missing and "refusing" not in missing
    assert "refusing to load" in untrusted and "does not exist" not in untrusted


def test_rl_checkpoints_resolve_from_outside_the_repository(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, _ = run_cli(["run", "dolly", "--policy", "rl:checkpoints/ppo_single",
                            "--max-steps", "3"], capfd)
    assert code == 0 and "3 steps" in out


def short_shot(tmp_path: Path, name: str, duration_s: float) -> Path:
    """A library shot cut to `duration_s`, as a YAML file."""
    library = ROOT / "cinema_env" / "shotfile" / "library"
    data = yaml.safe_load((library / f"{name}.yaml").read_text())
    data["duration_s"] = duration_s
    data.pop("events", None)
    path = tmp_path / f"{name}_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_full_length_run_ends_its_progress_bar_at_n_of_n(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    shot = short_shot(tmp_path, "dolly", 0.4)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    code, out, err = run_cli(["run", str(shot), "--policy", "hover"], capfd)
    assert code == 0 and "12 steps" in out
    bar = [line for line in err.replace("\r", "\n").splitlines() if "/12" in line]
    assert bar and "12/12" in bar[-1]


def test_no_progress_and_a_pipe_draw_no_bar(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    shot = short_shot(tmp_path, "dolly", 0.2)
    _, _, err = run_cli(["run", str(shot), "--policy", "hover"], capfd)  # stderr: not a tty
    assert "6/6" not in err
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    _, _, err = run_cli(["run", str(shot), "--policy", "hover", "--no-progress"], capfd)
    assert "6/6" not in err


def test_bench_mpcc_takes_comma_lists(capfd: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(["bench-mpcc", "--json", "--steps", "2", "--drones", "1,2",
                            "--solvers", "rti"], capfd)
    assert code == 0
    rows = json.loads(out)["results"]
    assert [(r["drones"], r["solver"]) for r in rows] == [(1, "rti"), (2, "rti")]


def test_bench_train_prints_its_table_without_full_infos(
    capfd: pytest.CaptureFixture[str],
) -> None:
    pytest.importorskip("stable_baselines3")
    code, out, _ = run_cli(["bench-train", "--steps", "64", "--n-envs", "1"], capfd)
    assert code == 0
    header, row = out.strip().splitlines()[-2:]
    assert header.split()[:3] == ["algo", "n_envs", "steps/s"]
    algo, n_envs, rate, full, _ = row.split()
    assert (algo, n_envs, full) == ("ppo", "1", "-") and float(rate) > 0


def test_bench_expands_generated_seed_ranges(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    code, _, _ = run_cli(["bench", "--scenarios", "generated:1000-1001:1", "--policies", "hover",
                          "--seeds", "1", "--max-steps", "3", "--no-progress",
                          "--out", str(tmp_path / "b")], capfd)
    assert code == 0
    results = json.loads((tmp_path / "b" / "results.json").read_text())
    assert sorted({r["scenario"] for r in results["records"]}) == [
        "generated:1000:1", "generated:1001:1"]
