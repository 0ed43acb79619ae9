"""``adaptnav simulate``: a wire-v1 recording that the recording reader gives back message for message."""

import json
from argparse import Namespace
from collections import Counter

from adaptnav.apps.cli import main
from adaptnav.apps.simulate import run_simulate
from adaptnav.io.mcap.recording import read_recording, recording_axes, seconds_to_ns
from adaptnav.sim import builtin_scenarios, load_scenario, simulate
from adaptnav.wire.parse import parse_command, parse_sample
from adaptnav.wire.schema import decode_truth


def _args(**kw):
    return Namespace(**({"scenario": None, "output": None, "seed": None, "list": False} | kw))


def test_the_recording_holds_every_simulated_message(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert run_simulate(_args(scenario="schedule_vpv", output=str(out), seed=9)) == 0
    assert capsys.readouterr().out == (f"{out}: 15602 messages, 8100 sensor samples over 1500 s, "
                                       "vehicles aircraft (1 axes), seed 9\n")
    expected = list(simulate(load_scenario("schedule_vpv"), seed=9).messages())
    got = list(read_recording(out))
    assert len(got) == len(expected)
    assert Counter(m.topic for m in got) == Counter({
        "adaptnav/aircraft/sensor/doppler": 7500, "adaptnav/aircraft/sensor/radio": 600,
        "adaptnav/aircraft/truth": 7500, "adaptnav/aircraft/command": 2})
    for m, sim in zip(got, expected, strict=True):
        assert m.log_time_ns == m.publish_time_ns == seconds_to_ns(sim.t)
        if sim.topic_kind == "sensor":
            assert m.topic == f"adaptnav/{sim.vehicle}/sensor/{sim.sensor}"
            assert parse_sample(m.data) == sim.payload
        elif sim.topic_kind == "truth":
            assert decode_truth(m.data) == sim.payload
        else:
            assert parse_command(m.data) == sim.payload
    assert recording_axes(out) == {"aircraft": ["along"]}


def test_the_console_command_writes_a_two_vehicle_recording(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "multi_vehicle"]) == 0
    assert "multi_vehicle.mcap: 13199 messages" in capsys.readouterr().out
    axes = ["along", "cross"]
    assert recording_axes(tmp_path / "multi_vehicle.mcap") == {"air1": axes, "air2": axes}
    first = next(read_recording(tmp_path / "multi_vehicle.mcap"))
    assert first.topic == "adaptnav/air1/sensor/doppler" and json.loads(first.data)["t"] == 0.0


def test_list_and_errors(tmp_path, capsys):
    assert run_simulate(_args(list=True)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_scenarios()
    assert "Position meter alone" in next(line for line in lines if line.startswith("aircraft_position "))
    assert run_simulate(_args(scenario="nope")) == 2
    assert "adaptnav simulate: unknown scenario 'nope'" in capsys.readouterr().err
    assert run_simulate(_args()) == 2
    assert run_simulate(_args(scenario="ship", output=str(tmp_path / "no" / "dir.mcap"))) == 1
    assert "cannot write" in capsys.readouterr().err


def test_a_bad_seed_is_a_clear_error(capsys):
    assert run_simulate(_args(scenario="aircraft_position", seed=-3)) == 2
    assert "seed must be a non-negative integer" in capsys.readouterr().err
