"""The docs stand alone: every link and file name in README.md and docs/ resolves inside the
repository, tables are well formed, and the loader's documented error messages are the ones it
prints."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

from cinema_env.shotfile import ScenarioError, loads

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])
_SKIPPED = {"build", "dist", "runs", "out", "__pycache__"}
TOP_LEVEL = {p.name for p in ROOT.iterdir() if not p.name.startswith(".")} - _SKIPPED | {".ci"}
"""Top-level names of the checkout; output folders (`runs/` after a demo or a bench) are
not the repository's, so the docs' output paths under them are not checked."""
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_FILE_NAME = re.compile(r"^[\w.-]+\.(py|md|c|cpp|toml|txt|yaml|png|json|sh)$")
NOT_IN_THE_REPOSITORY = {
    "results.json": "written by `cinema bench`",
    "shot.yaml": "the example file name of docs/scenarios.md's error messages",
    "pybullet.c": "PyBullet's own source, cited by the plugin's design note",
}
"""File names the docs mention that are outputs or other projects' files, not ours."""




@functools.cache
def _repository_names() -> frozenset[str]:
    """The names of every file and folder of the repository (not .venv, caches or builds)."""
    names = set()
    for path in ROOT.rglob("*"):
        parts = path.relative_to(ROOT).parts
        if not any(p.startswith(".") and p != ".ci" or p in _SKIPPED for p in parts):
            names.add(path.name)
    return frozenset(names)


def _ids(paths: list[Path]) -> list[str]:
    return [str(p.relative_to(ROOT)) for p in paths]


def _prose(text: str) -> str:
    """The text outside fenced code blocks."""
    return _FENCE.sub("", text)


@pytest.mark.parametrize("doc", DOCS, ids=_ids(DOCS))
def test_every_link_resolves_inside_the_repository(doc: Path) -> None:
    broken = []
    for target in _LINK.findall(_prose(doc.read_text(encoding="utf-8"))):
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            continue  # a web address or an anchor of the same page
        path = (doc.parent / target.split("#")[0]).resolve()
        if not path.exists() or not path.is_relative_to(ROOT):
            broken.append(target)
    assert not broken, f"{doc.name}: links that do not resolve: {broken}"


def _named_paths(text: str) -> list[str]:
    """Code spans that name a repository path (``cinema_env/model.py``, ``docs/``) or a file
    (``quickstart.py``)."""
    names = []
    for span in _CODE_SPAN.findall(text):
        token = span.strip()
        first = token.split("/")[0]
        if "/" in token and first in TOP_LEVEL and (
            token.endswith("/") or "." in token.rsplit("/", 1)[-1]
        ) or _FILE_NAME.match(token):
            names.append(token)
    return names


@pytest.mark.parametrize("doc", DOCS, ids=_ids(DOCS))
def test_every_file_name_in_code_spans_exists(doc: Path) -> None:
    missing = []
    for name in _named_paths(_prose(doc.read_text(encoding="utf-8"))):
        if name in NOT_IN_THE_REPOSITORY:
            continue
        if "/" in name:
            if not list(ROOT.glob(name.rstrip("/"))):
                missing.append(name)
        elif name not in _repository_names():
            missing.append(name)
    assert not missing, f"{doc.name}: names no file of the repository has: {missing}"


def test_the_readme_tree_names_only_what_exists() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    tree = text.split("## What is inside", 1)[1].split("\n## ", 1)[0]
    names = re.findall(r"(?:^|\s)([\w.-]+(?:\.py|\.txt|/)|LICENSE)(?=\s)", tree, re.M)
    assert len(names) > 10
    missing = [n for n in names if n.rstrip("/") not in _repository_names()]
    assert not missing, f"README's tree names what does not exist: {missing}"


def _cells(row: str) -> int:
    """GitHub's cell count of a table row: unescaped pipes split it, also inside code."""
    return len(re.split(r"(?<!\\)\|", row.strip().strip("|")))


@pytest.mark.parametrize("doc", DOCS, ids=_ids(DOCS))
def test_tables_have_as_many_header_cells_as_delimiters(doc: Path) -> None:
    lines = _prose(doc.read_text(encoding="utf-8")).splitlines()
    bad = []
    for i in range(1, len(lines)):
        if re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", lines[i].strip()):
            header, width = lines[i - 1], _cells(lines[i])
            rows = [header] + [
                row for row in lines[i + 1:] if row.startswith("|")
            ][: next((k for k, row in enumerate(lines[i + 1:]) if not row.startswith("|")),
                     len(lines))]
            bad += [row[:60] for row in rows if _cells(row) != width]
    assert not bad, f"{doc.name}: table rows whose cell count is not the delimiter row's: {bad}"


def test_no_doc_or_docstring_refers_to_a_file_outside_the_repository() -> None:
    offenders = []
    for path in [*DOCS, *ROOT.glob("*/**/*.py"), ROOT / "quickstart.py"]:
        if ".venv" in path.parts or path == Path(__file__).resolve():
            continue
        text = path.read_text(encoding="utf-8")
        if "MATH.md" in text or "../shared" in text or re.search(r"^argv\[0\]=", text, re.M):
            offenders.append(str(path.relative_to(ROOT)))
    assert not offenders


_EXAMPLE = re.compile(r"<!-- error-example -->\s*```yaml\n(.*?)```\s*```\n(.*?)```", re.S)


def test_the_documented_loader_errors_are_what_it_prints() -> None:
    examples = _EXAMPLE.findall((ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8"))
    assert len(examples) >= 3
    for text, expected in examples:
        with pytest.raises(ScenarioError) as error:
            loads(text, source="shot.yaml")
        assert str(error.value) == expected.strip()
