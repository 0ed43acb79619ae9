"""The documents users have (README, docs/wire.md) stay true to the code."""

import re
from pathlib import Path

from adaptnav.types import Code, EventType, Mode

REPO = Path(__file__).resolve().parents[1]
WIRE = (REPO / "docs" / "wire.md").read_text()


def test_every_reason_code_event_type_and_mode_is_documented():
    codes = WIRE.split("| code | event types | meaning |", 1)[1].split("\n\n", 1)[0]
    table = set(re.findall(r"^\| `([a-z_]+)` \|", codes, flags=re.M))
    assert {c.value for c in Code} == table
    for value in (*EventType, *Mode):
        assert f"`{value}`" in WIRE, value


def test_the_readme_names_every_top_level_part_of_the_package():
    readme = (REPO / "README.md").read_text()
    layout = readme.split("## How it is built", 1)[1]
    for part in sorted((REPO / "adaptnav").iterdir()):
        if part.name.startswith("_") or part.suffix not in ("", ".py") or part.name == "__pycache__":
            continue
        assert f"{part.stem}" in layout, part.name


_CITED = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w.-]+\.md|(?:docs|theory|spec|notes|seed|shared)/[\w./-]*)")
"""A path a text cites: a Markdown file, or a folder of documents (``theory/``, ``docs/...``)."""


def _tracked_text_files():
    for path in sorted(REPO.rglob("*")):
        parts = set(path.relative_to(REPO).parts)
        if path.is_file() and not parts & {".git", ".venv", "__pycache__", ".ruff_cache", ".pytest_cache"} \
                and path.suffix in (".py", ".md", ".toml", ".txt", ".rst", ".cfg", ".service", ".json5", ""):
            yield path


def test_nothing_cites_a_file_the_repository_lacks():
    """Every Markdown file or document folder a file names exists, beside the file or from the root:
    users have the repository only (the design notes are docs/design.md)."""
    missing = []
    for path in _tracked_text_files():
        if path == Path(__file__).resolve():
            continue
        text = path.read_text(errors="replace")
        for cited in _CITED.findall(text):
            cited = cited.rstrip(".")
            if not any((base / cited).exists() for base in (REPO, path.parent)):
                missing.append(f"{path.relative_to(REPO)}: {cited}")
    assert missing == []
