"""Golden test: the replay outputs of every built-in scenario, clean and salted, are byte-identical
to those recorded in ``tests/golden/replay.json`` (write it anew with ``python tests/golden_replay.py``
after a deliberate change, and name the change in its commit)."""
import json

import pytest
from golden_config import golden_replay
from golden_replay import GOLDEN, golden_case

from adaptnav.sim import builtin_scenarios

CASES = json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("salted", [False, True], ids=["clean", "salted"])
@pytest.mark.parametrize("name", builtin_scenarios())
def test_replay_outputs_are_byte_identical_to_the_golden_ones(tmp_path, name, salted):
    key = f"{name}/{'salted' if salted else 'clean'}"
    assert golden_case(tmp_path, name, salted, golden_replay) == CASES[key]
