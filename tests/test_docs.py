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
