"""Replay honours the wire-v1 contract on every built-in scenario, clean and salted with bad input,
checked by the project's own restatement of the contract and, where a checkout has it, by the
shared ``wire_check.py``."""

import subprocess
import sys

import pytest
from contract import WIRE_CHECK, record_scenario, scenario_group, wire_contract_problems

from adaptnav.apps.replay import replay
from adaptnav.sim import builtin_scenarios


@pytest.mark.parametrize("salted", [False, True], ids=["clean", "salted"])
@pytest.mark.parametrize("name", [pytest.param(name, marks=scenario_group(name)) for name in builtin_scenarios()])
def test_replay_meets_the_contract(tmp_path, name, salted):
    inp, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    bad = record_scenario(inp, name, salted)
    stats = replay(inp, out)
    assert stats.rejected >= bad
    assert wire_contract_problems(inp, out) == []
    if WIRE_CHECK.exists():
        result = subprocess.run([sys.executable, str(WIRE_CHECK), str(inp), str(out)],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stdout + result.stderr
        assert f", {bad} malformed, 0 problem(s)" in result.stdout
