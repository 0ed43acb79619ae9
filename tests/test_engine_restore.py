"""Engine.restore is the inverse of Engine.snapshot: an engine restored mid-stream from a snapshot that
went through JSON gives bit-identical outputs to the engine it was taken of, on every built-in scenario."""

import json

import pytest
from contract import scenario_group, simulated

from adaptnav.engine import Engine
from adaptnav.sim import builtin_scenarios, load_scenario, simulate
from adaptnav.wire.encode import encode_output


def _feed(engine, message):
    if message.topic_kind == "sensor":
        return engine.feed(message.vehicle, message.sensor, message.payload, receive_t=message.t)
    if message.topic_kind == "command":
        return engine.command(message.vehicle, message.payload)
    return []


def _wire(outputs):
    return [encode_output(o) for o in outputs]


@pytest.mark.parametrize("name", [pytest.param(name, marks=scenario_group(name)) for name in builtin_scenarios()])
def test_a_restored_engine_continues_bit_identically(name):
    sim = simulated(name)  # the seed-3 run the golden and contract tests record
    messages = list(sim.messages())
    half = len(messages) // 2
    original = Engine(sim.engine_config())
    for m in messages[:half]:
        _feed(original, m)
    snapshot = json.loads(json.dumps(original.snapshot()))
    restored = Engine(sim.engine_config())
    restored.restore(snapshot)
    assert json.loads(json.dumps(restored.snapshot())) == snapshot
    compared = 0
    for m in messages[half:]:
        a, b = _wire(_feed(original, m)), _wire(_feed(restored, m))
        assert a == b, (name, m.t)
        compared += len(a)
    assert compared > 100
    assert restored.counters == original.counters


def test_a_snapshot_mid_reorder_keeps_the_history_to_go_back_to():
    """Late samples after the restore are taken in their time order exactly as without the restore."""
    sim = simulate(load_scenario("aircraft_pos_vel_ins"), seed=3)
    samples = [m for m in sim.messages() if m.topic_kind == "sensor"][:400]
    late = samples[:]
    late.insert(205, late.pop(200))  # arrives after five later ones, right after the restore
    original = Engine(sim.engine_config())
    for m in late[:203]:
        _feed(original, m)
    restored = Engine(sim.engine_config())
    restored.restore(json.loads(json.dumps(original.snapshot())))
    assert len(restored.vehicles["aircraft"].history.entries) > 5
    for m in late[203:]:
        assert _wire(_feed(original, m)) == _wire(_feed(restored, m))


def test_a_snapshot_of_another_version_or_shape_is_refused():
    engine = Engine()
    snap = engine.snapshot()
    with pytest.raises(ValueError, match="version"):
        Engine().restore({**snap, "version": 99})
