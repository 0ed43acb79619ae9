"""Golden test: the replay outputs of the built-in scenarios, clean and salted, are identical to
those recorded in ``tests/golden/replay.json`` (write it anew with ``python tests/golden_replay.py``
after a deliberate change, and name the change in its commit)."""
import json

import pytest
from contract import scenario_group
from golden_config import golden_replay
from golden_replay import GOLDEN, golden_case

CASES = json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("key", [pytest.param(key, marks=scenario_group(key.split("/")[0])) for key in sorted(CASES)])
def test_replay_outputs_are_byte_identical_to_the_golden_ones(tmp_path, key):
    name, variant = key.split("/")
    assert golden_case(tmp_path, name, variant == "salted", golden_replay) == CASES[key]
