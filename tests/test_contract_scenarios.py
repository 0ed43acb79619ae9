"""Replay honours the wire-v1 contract on every built-in scenario, clean and salted with bad input,
checked by the project's own restatement of the contract and, where a checkout has it, by the
shared ``wire_check.py``."""

import subprocess
import sys

import pytest
from contract import WIRE_CHECK, wire_contract_problems

from adaptnav.io.mcap_io import RecordingWriter, seconds_to_ns
from adaptnav.io.replay import replay
from adaptnav.sim import builtin_scenarios, load_scenario, simulate
from adaptnav.sim.cli import write_simulation

# Malformed for every reader of the contract; each goes to one of the vehicle's sensor topics.
SALT = [
    b'{"t":%(t)s,"kind":"position","value":[NaN]}',
    b'{"t":%(t)s,"kind":"velocity","value":"fast"}',
    b'{"kind":"position","value":[1]}',
    b'{"t":%(t)s,"kind":"sonar","value":[1]}',
    b"\x00\x01 not json",
    b'{"t":-1e999,"kind":"position","value":[1]}',
]


def _record(path, name: str, salted: bool) -> int:
    """Write the scenario with, if ``salted``, bad messages spread over it; returns how many."""
    scenario = load_scenario(name)
    sim = simulate(scenario, seed=3)
    bad = 0
    with RecordingWriter(path) as w:
        write_simulation(sim, w)
        if salted:
            for vehicle, axes in sim.axes.items():
                sensors = sorted(sim.vehicles[vehicle].sensors)
                for i, payload in enumerate(SALT):
                    t = scenario.duration * (i + 1) / (len(SALT) + 2)
                    topic = f"adaptnav/{vehicle}/sensor/{sensors[i % len(sensors)]}"
                    w.write(topic, payload % {b"t": repr(t).encode()}, seconds_to_ns(t), seconds_to_ns(t))
                    bad += 1
                # a sample with one axis too many
                w.write(f"adaptnav/{vehicle}/sensor/{sensors[0]}",
                        b'{"t":1.0,"kind":"position","value":[%s]}' % b",".join([b"0"] * (len(axes) + 1)),
                        seconds_to_ns(scenario.duration), seconds_to_ns(scenario.duration))
                bad += 1
    return bad


@pytest.mark.parametrize("salted", [False, True], ids=["clean", "salted"])
@pytest.mark.parametrize("name", builtin_scenarios())
def test_replay_meets_the_contract(tmp_path, name, salted):
    inp, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    bad = _record(inp, name, salted)
    stats = replay(inp, out)
    assert stats.rejected >= bad
    assert wire_contract_problems(inp, out) == []
    if WIRE_CHECK.exists():
        result = subprocess.run([sys.executable, str(WIRE_CHECK), str(inp), str(out)],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stdout + result.stderr
        assert f", {bad} malformed, 0 problem(s)" in result.stdout
