"""Offline replay end to end: the wire-v1 replay contract, determinism, bad input, the command line.

:func:`wire_contract_problems` is a self-contained statement of what a replay output owes its
input (the properties of the shared ``wire_check.py``, which users' machines do not have, made
stricter); other tests can import it to check any IN/OUT pair.
"""

import io
import json
import math
import random
import subprocess
import sys
from collections import Counter, defaultdict

import pytest
from contract import REPO, WIRE_CHECK, _messages, wire_contract_problems, write_raw
from mcap.reader import make_reader

from adaptnav.apps import replay as replay_module
from adaptnav.apps.cli import main as cli_main
from adaptnav.apps.replay import replay, replay_messages
from adaptnav.io.mcap.recording import RecordingWriter, read_recording, seconds_to_ns
from adaptnav.types import Command, Estimate, Event, SensorSample, Truth
from adaptnav.wire.encode import encode_command, encode_estimate, encode_event, encode_sample, encode_truth
from adaptnav.wire.ingest import Ingest

# ---------------------------------------------------------------- recordings

SENSORS = {"gnss": ("position", 1.0, 3.0), "dvl": ("velocity", 0.2, 0.05), "imu": ("acceleration", 0.1, 0.01)}
CONFIG = """
gate_sigma = 8.0
[sensors.gnss]
kind = "position"
sigma2 = 9.0
[sensors.dvl]
kind = "velocity"
sigma2 = 5e-4
[sensors.imu]
kind = "acceleration"
sigma2 = 1e-5
Omega = 0.0
"""


def _truth(vehicle, t):
    """Constant-velocity tracks far apart, so that a mix-up of axes or vehicles shows."""
    start, speed = {"v1": ((1.0e4, -1.0e4), (2.0, -1.0)), "v2": ((5.0e3,), (0.5,))}[vehicle]
    return tuple(s + u * t for s, u in zip(start, speed, strict=True)), speed


def _simulated(duration=60.0, seed=0):
    """(vehicle, sensor or None, SensorSample | Truth | Command) in time order for two vehicles."""
    rng = random.Random(seed)
    items = []
    for vehicle, sensors in (("v1", ("gnss", "dvl", "imu")), ("v2", ("gnss", "dvl"))):
        for sensor in sensors:
            kind, period, noise = SENSORS[sensor]
            for k in range(1, int(duration / period) + 1):
                t = round(k * period, 9)
                position, velocity = _truth(vehicle, t)
                exact = {"position": position, "velocity": velocity, "acceleration": (0.0,) * len(position)}
                value = tuple(x + rng.gauss(0.0, noise) for x in exact[kind])
                items.append((t, vehicle, sensor, SensorSample(t, kind, value, seq=k)))
        for k in range(int(duration) + 1):
            items.append((float(k), vehicle, None, Truth(float(k), *_truth(vehicle, float(k)))))
    items.append((duration / 2, "v1", None, Command("sensor_off", "dvl", duration / 2)))
    items.append((duration / 2 + 5, "v1", None, Command("sensor_on", "dvl", duration / 2 + 5)))
    items.sort(key=lambda item: item[0])
    return items


def _write_simulated(path, prefix="adaptnav", extra=()):
    """Write the simulated run; ``extra`` are raw (vehicle, topic suffix, t, payload) messages to mix in.

    Without extras it is a proper recording (RecordingWriter); with them, possibly badly named
    topics included, a schemaless one.
    """
    rows = []
    for t, vehicle, sensor, payload in _simulated():
        if isinstance(payload, SensorSample):
            rows.append((t, f"{prefix}/{vehicle}/sensor/{sensor}", encode_sample(payload)))
        elif isinstance(payload, Truth):
            rows.append((t, f"{prefix}/{vehicle}/truth", encode_truth(payload)))
        else:
            rows.append((t, f"{prefix}/{vehicle}/command", encode_command(payload)))
    rows += [(t, f"{prefix}/{vehicle}/{suffix}", data) for vehicle, suffix, t, data in extra]
    rows.sort(key=lambda row: row[0])
    if extra:
        return write_raw(path, [(key, seconds_to_ns(t), data) for t, key, data in rows])
    with RecordingWriter(path, axes={"v1": ["along", "cross"], "v2": ["along"]}) as w:
        for t, key, data in rows:
            w.write(key, data, seconds_to_ns(t), seconds_to_ns(t))
    return path


def _outputs(path):
    """Decoded output payloads per topic."""
    out = defaultdict(list)
    for key, log_time, data in _messages(path):
        out[key].append((log_time, json.loads(data)))
    return out


# ---------------------------------------------------------------- a clean run


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("clean")
    inp = _write_simulated(d / "in.mcap", prefix="fleet/north")
    (d / "engine.toml").write_text(CONFIG)
    assert cli_main(["replay", str(inp), "--output", str(d / "out.mcap"), "--config", str(d / "engine.toml"),
                     "--no-progress"]) == 0
    return inp, d / "out.mcap"


def test_a_clean_replay_meets_the_contract(clean_run):
    assert wire_contract_problems(*clean_run) == []


def test_outputs_go_to_the_input_prefix_per_vehicle(clean_run):
    out = _outputs(clean_run[1])
    assert set(out) == {f"fleet/north/{v}/{k}" for v in ("v1", "v2") for k in ("estimate", "params", "event")}
    n_samples = {"v1": 60 + 300 + 600, "v2": 60 + 300}
    for vehicle, n in n_samples.items():
        estimates = out[f"fleet/north/{vehicle}/estimate"]
        assert len(estimates) == n
        assert all(log_time == seconds_to_ns(e["t"]) for log_time, e in estimates)
        assert [e["seq"] for _, e in estimates] == list(range(1, n + 1))
    joined = {e["sensor"] for _, e in out["fleet/north/v1/event"] if e["type"] == "sensor_joined"}
    assert joined == {"gnss", "dvl", "imu"}
    assert all(log_time == seconds_to_ns(p["t"]) for log_time, p in out["fleet/north/v1/params"])


def test_estimates_follow_each_vehicle_and_axis(clean_run):
    out = _outputs(clean_run[1])
    for vehicle in ("v1", "v2"):
        _, last = out[f"fleet/north/{vehicle}/estimate"][-1]
        position, velocity = _truth(vehicle, last["t"])
        assert len(last["position"]) == len(position)
        for axis, (estimated, true) in enumerate(zip(last["position"], position, strict=True)):
            assert abs(estimated - true) < 10.0, (vehicle, axis, estimated, true)
        for estimated, true in zip(last["velocity"], velocity, strict=True):
            assert abs(estimated - true) < 0.5


def test_the_dvl_commands_change_the_structure_in_use(clean_run):
    estimates = [e for _, e in _outputs(clean_run[1])["fleet/north/v1/estimate"]]
    during = [e["sensors"] for e in estimates if 30.0 < e["t"] < 35.0]
    after = [e["sensors"] for e in estimates if e["t"] > 35.0]
    assert during and all("dvl" not in s for s in during)
    assert after and all("dvl" in s for s in after)


def test_axes_metadata_is_carried_to_the_output(clean_run):
    with open(clean_run[1], "rb") as f:
        (record,) = make_reader(f).iter_metadata()
    assert record.metadata == {"axes.v1": "along,cross", "axes.v2": "along"}


def test_a_replay_in_another_process_with_another_hash_seed_is_byte_identical(clean_run, tmp_path):
    inp, first = clean_run
    (tmp_path / "engine.toml").write_text(CONFIG)
    command = [sys.executable, "-m", "adaptnav.apps.cli", "replay", str(inp), "-o", str(tmp_path / "other.mcap"),
               "--config", str(tmp_path / "engine.toml")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=REPO,
                            env={"PYTHONPATH": str(REPO), "PYTHONHASHSEED": "12345"})
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "other.mcap").read_bytes() == first.read_bytes()


def test_two_replays_of_one_input_are_byte_identical(clean_run, tmp_path):
    inp, first = clean_run
    (tmp_path / "engine.toml").write_text(CONFIG)
    from adaptnav.config import EngineConfig, with_adaptive_roles

    # the command plays the adaptive roles the configuration leaves open; the library call is told to
    config = with_adaptive_roles(EngineConfig.from_toml(tmp_path / "engine.toml"))
    stats = replay(inp, tmp_path / "again.mcap", config)
    assert (tmp_path / "again.mcap").read_bytes() == first.read_bytes()
    assert stats.samples == 1320 and stats.estimates == 1320 and stats.commands == 2
    assert stats.ignored == 2 * 61 and stats.rejected == 0 and stats.input_error is None


# ---------------------------------------------------------------- bad input

# Malformed samples, as strictly as wire-v1 states it (and the shared wire_check reads it):
# (vehicle, sensor, t, payload, reason, code).
SALT = [
    ("v1", "gnss", 10.5, b'{"t":10.5,"kind":"position","value":[NaN,1]}', "non-finite value", "non_finite"),
    ("v1", "gnss", 11.5, b'{"t":11.5,"kind":"position","value":["1","2"]}', "value not a number", "bad_value"),
    ("v1", "dvl", 12.1, b'{"kind":"velocity","value":[1,2]}', "missing field 't'", "missing_field"),
    ("v1", "dvl", 12.3, b'{"t":12.3,"kind":"velocity"}', "missing field 'value'", "missing_field"),
    ("v1", "dvl", 13.0, b'{"t":13.0,"kind":"velocity","value":[0,0]}', "not after", "not_increasing"),  # duplicate
    ("v1", "imu", 14.0, b'{"t":3.0,"kind":"acceleration","value":[0,0]}', "not after", "not_increasing"),  # back
    ("v1", "gnss", 15.5, b'{"t":15.5,"kind":"position","value":[1,2,3]}', "axes", "axis_count"),
    ("v1", "gnss", 16.5, b'{"t":16.5,"kind":"position","value":5}', "axes", "axis_count"),
    ("v1", "imu", 17.05, b"\x00\x9f garbage {", "not JSON", "not_json"),
    ("v1", "imu", 17.15, b'{"t":17.15,"kind":"gravity","value":[0,0]}', "unknown kind 'gravity'", "unknown_kind"),
    ("v2", "gnss", 18.5, b'{"t":Infinity,"kind":"position","value":1}', "t not a finite number", "bad_time"),
    ("v2", "dvl", 19.1, b'{"t":19.1,"kind":"velocity","value":[1e999]}', "non-finite value", "non_finite"),
    ("v2", "dvl", 19.3, b"[19.3, 1]", "not a JSON object", "not_object"),
    ("v1", "gnss", 20.5, b'{"t":20.5,"kind":"position","value":[true,false]}', "value not a number", "bad_value"),
    ("v1", "gnss", 21.5, b'{"t":"21.5","kind":"position","value":[1,2]}', "t not a finite number", "bad_time"),
    ("v2", "gnss", 22.5, b'{"t":22.5,"kind":"position","value":[]}', "value has no axes", "empty_value"),
    ("v1", "gnss 1", 23.5, b'{"t":23.5,"kind":"position","value":[1,2]}', "sensor name 'gnss 1'", "bad_name"),
    ("v1", "gnss", 23.6, b'{"t":23.6,"kind":"position","value":[' + b"[" * 5000 + b"]" * 5000 + b"]}",
     "value not a number", "bad_value"),
]
# Well-formed, but beyond adaptnav's limits (wire-v1: "physically impossible" messages are skipped too).
BEYOND_LIMITS = [
    ("v1", "gnss", 23.7, b'{"t":23.7,"kind":"position","value":[1,2],"pad":"' + b"x" * 70000 + b'"}',
     "bytes, limit", "too_large"),
    ("v1", "gnss2", 23.8, b'{"t":1e308,"kind":"position","value":[1,2]}', "beyond", "time_implausible"),
]
# Malformed hints are dropped, not the sample: each of these gets its estimate.
ODD_BUT_WELL_FORMED = [
    ("v1", "gnss", 24.5, b'{"t":24.5,"kind":"position","value":[1,2],"std":[-1,0],"seq":"x"}', "", ""),
]
BAD_COMMANDS = [
    ("v1", 25.0, b'{"type":"sensor_off","sensor":"a b"}', "command: sensor not a name", "bad_name"),
    ("v1", 25.5, b'{"sensor":"gnss"}', "command: missing field 'type'", "missing_field"),
    ("v2", 26.0, b'{"type":"self_destruct","t":26.0}', "unknown command 'self_destruct'", "unknown_command"),
]
# Ignored: not read by replay at all.
OLD_ESTIMATE = Estimate("v1", 27.0, 1, (0.0,), (0.0,), (1.0,), (1.0,), (), "normal")
FOREIGN = [
    ("v1", "estimate", 27.0, encode_estimate(OLD_ESTIMATE)),
    ("v1", "event", 28.0, encode_event(Event("v1", 28.0, "fault"))),
]


def _salted(path, salt):
    extra = [(v, f"sensor/{s}", t, data) for v, s, t, data, _, _ in salt]
    extra += [(v, "command", t, data) for v, t, data, _, _ in BAD_COMMANDS]
    extra += [(v, kind, t, data) for v, kind, t, data in FOREIGN]
    return _write_simulated(path, extra=extra)


@pytest.fixture(scope="module")
def salted_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("salted")
    inp = _salted(d / "in.mcap", SALT + BEYOND_LIMITS + ODD_BUT_WELL_FORMED)
    stats = replay(inp, d / "out.mcap")
    return inp, d / "out.mcap", stats


def test_a_salted_replay_meets_the_contract(salted_run):
    inp, out, _ = salted_run
    assert wire_contract_problems(inp, out) == []


def test_every_bad_message_gets_exactly_one_input_rejected_event_with_its_reason_and_code(salted_run):
    _, out, stats = salted_run
    outputs = _outputs(out)
    rejected = {vehicle: [e for _, e in outputs[f"adaptnav/{vehicle}/event"] if e["type"] == "input_rejected"]
                for vehicle in ("v1", "v2")}
    bad = [(v, t, why, code) for v, _, t, _, why, code in SALT + BEYOND_LIMITS]
    bad += [(v, t, why, code) for v, t, _, why, code in BAD_COMMANDS]
    assert sum(map(len, rejected.values())) == len(bad) == stats.rejected
    log_times = {seconds_to_ns(t) for _, t, _, _ in bad}
    for vehicle, t, reason, code in bad:
        (event,) = [e for log_time, e in outputs[f"adaptnav/{vehicle}/event"]
                    if log_time == seconds_to_ns(t) and e["type"] == "input_rejected"]
        assert reason in event["detail"] and event["code"] == code, (reason, code, event)
    assert all(log_time in log_times for v in ("v1", "v2") for log_time, e in outputs[f"adaptnav/{v}/event"]
               if e["type"] == "input_rejected")
    assert sum(stats_count for stats_count in Counter(e["code"] for es in rejected.values() for e in es).values()) \
        == len(bad)


def test_rejections_carry_the_sample_time_when_it_is_readable(salted_run):
    events = {e["detail"]: e for _, e in _outputs(salted_run[1])["adaptnav/v1/event"]}
    nan_event = next(e for d, e in events.items() if d.startswith("non-finite"))
    assert nan_event["t"] == 10.5 and nan_event["sensor"] == "gnss"


def test_salted_stats_count_what_was_read(salted_run):
    _, _, stats = salted_run
    n_bad = len(SALT) + len(BEYOND_LIMITS)
    n_odd = len(ODD_BUT_WELL_FORMED)
    assert stats.samples == 1320 + n_odd + n_bad and stats.estimates == 1320 + n_odd
    assert stats.commands == 2 + len(BAD_COMMANDS) and stats.ignored == 2 * 61 + len(FOREIGN)
    assert stats.messages == stats.samples + stats.commands + stats.ignored


@pytest.mark.skipif(not WIRE_CHECK.exists(), reason="the shared wire_check.py is not on this machine")
def test_the_shared_wire_check_passes_a_salted_replay(tmp_path):
    inp = _salted(tmp_path / "in.mcap", SALT + ODD_BUT_WELL_FORMED)
    replay(inp, tmp_path / "out.mcap")
    result = subprocess.run([sys.executable, str(WIRE_CHECK), str(inp), str(tmp_path / "out.mcap")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    n = 1320 + len(ODD_BUT_WELL_FORMED)
    assert result.stdout.strip().endswith(f"{n} well-formed samples, {len(SALT)} malformed, 0 problem(s)")


def test_the_contract_check_catches_broken_outputs(salted_run, tmp_path):
    inp, out, _ = salted_run
    rows = list(_messages(out))
    first_estimate = next(i for i, (key, _, _) in enumerate(rows) if key.endswith("/estimate"))
    e = json.loads(rows[first_estimate][2])
    mutations = {
        "dropped": None,
        "nan": json.dumps({**e, "position": [math.nan, *e["position"][1:]]}).encode(),
        "negative": json.dumps({**e, "var_velocity": [-1.0] * len(e["var_velocity"])}).encode(),
        "shifted": json.dumps({**e, "t": e["t"] + 1e-3}).encode(),
        "axes": json.dumps({**e, "position": e["position"][:1]}).encode(),
        "no-mode": json.dumps({k: v for k, v in e.items() if k != "mode"}).encode(),
    }
    for name, replacement in mutations.items():
        broken = tmp_path / f"{name}.mcap"
        with RecordingWriter(broken) as w:
            for i, (k, t, d) in enumerate(rows):
                if i != first_estimate:
                    w.write(k, d, t, t)
                elif replacement is not None:
                    w.write(k, replacement, t, t)
        assert wire_contract_problems(inp, broken), name
    silent = tmp_path / "silent.mcap"
    with RecordingWriter(silent) as w:
        for k, t, d in rows:
            if b"input_rejected" not in d:
                w.write(k, d, t, t)
    assert any("input_rejected" in p for p in wire_contract_problems(inp, silent))


# ---------------------------------------------------------------- batches


def test_outputs_do_not_depend_on_the_batch_size(salted_run, monkeypatch):
    inp, out, _ = salted_run
    expected = list(_messages(out))
    assert len(list(read_recording(inp))) > 5 * replay_module.BATCH
    for size in (1, 7, 1000):
        monkeypatch.setattr(replay_module, "BATCH", size)
        ingest = Ingest()
        assert list(replay_messages(read_recording(inp), ingest)) == expected, size
        assert ingest.stats.estimates == 1320 + len(ODD_BUT_WELL_FORMED)
        assert ingest.stats.rejected == len(SALT) + len(BEYOND_LIMITS) + len(BAD_COMMANDS)


class _InputFailedError(Exception):
    pass


def _failing_after(messages, n):
    yield from messages[:n]
    raise _InputFailedError(f"input failed after {n} messages")


@pytest.mark.parametrize("n", [0, 1, 255, 256, 257, 1000])
def test_a_failing_input_gets_the_outputs_of_every_message_before_the_failure(clean_run, n):
    messages = list(read_recording(clean_run[0]))
    complete = list(replay_messages(messages[:n], Ingest()))
    ingest = Ingest()
    got = []
    with pytest.raises(_InputFailedError):
        got.extend(replay_messages(_failing_after(messages, n), ingest))
    assert got == complete
    stats = ingest.stats
    assert stats.messages == n and stats.estimates == sum(key.endswith("/estimate") for key, _, _ in got)


# ---------------------------------------------------------------- the command line


def _replay_cli(tmp_path, inp, *extra):
    out = tmp_path / "out.mcap"
    return cli_main(["replay", str(inp), "--output", str(out), *extra]), out


@pytest.mark.parametrize(("content", "reason"), [
    (None, "cannot open"),
    (b"not an mcap file at all", "not an MCAP file"),
    (b"\x89MCAP0\r\n\x01\x02", "truncated or damaged after 0 readable messages"),
])
def test_an_unreadable_input_exits_1_with_one_line_and_no_output(tmp_path, capsys, content, reason):
    inp = tmp_path / "in.mcap"
    if content is not None:
        inp.write_bytes(content)
    code, out = _replay_cli(tmp_path, inp)
    err = capsys.readouterr().err
    assert code == 1 and reason in err and err.count("\n") == 1 and err.startswith("adaptnav replay: ")
    assert not out.exists() and list(tmp_path.glob("*.partial")) == []


def test_a_truncated_input_is_replayed_as_far_as_it_goes(tmp_path, capsys):
    simulated = _messages(_write_simulated(tmp_path / "sim.mcap"))
    full = write_raw(tmp_path / "full.mcap", simulated, chunk_size=4096)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    code, out = _replay_cli(tmp_path, cut)
    err = capsys.readouterr().err
    assert code == 0 and "warning: " in err and "truncated" in err
    n = len(_outputs(out)["adaptnav/v1/estimate"])
    assert 200 < n < 800
    problems = wire_contract_problems(full, out)
    assert problems and all("well-formed samples produced no estimate" in p for p in problems)


def test_the_config_file_is_used(tmp_path, capsys):
    inp = _write_simulated(tmp_path / "in.mcap")
    config = tmp_path / "three_axes.toml"
    config.write_text('[vehicles.v1]\naxes = ["x", "y", "z"]\n')
    code, out = _replay_cli(tmp_path, inp, "--config", str(config))
    assert code == 0
    outputs = _outputs(out)
    assert "adaptnav/v1/estimate" not in outputs  # every 2-axis sample disagrees with the configured 3 axes
    assert len(outputs["adaptnav/v2/estimate"]) == 360
    assert "960 input_rejected" in capsys.readouterr().err  # its commands only announce the dvl
    with open(out, "rb") as f:
        (record,) = make_reader(f).iter_metadata()
    assert record.metadata == {"axes.v1": "x,y,z", "axes.v2": "along"}  # the configuration wins


def test_a_bad_config_file_exits_2(tmp_path, capsys):
    inp = _write_simulated(tmp_path / "in.mcap")
    config = tmp_path / "bad.toml"
    config.write_text("gate_sigma = -1\n")
    code, out = _replay_cli(tmp_path, inp, "--config", str(config))
    assert code == 2 and "configuration" in capsys.readouterr().err and not out.exists()


def test_a_service_configuration_serves_replay_too(tmp_path):
    inp = _write_simulated(tmp_path / "in.mcap")
    config = tmp_path / "service.toml"
    config.write_text('[zenoh]\nprefix = "adaptnav"\n\n[engine]\ngate_sigma = 5.0\n\n'
                      '[engine.vehicles.v1]\naxes = ["along"]\n')
    code, out = _replay_cli(tmp_path, inp, "--config", str(config))
    assert code == 0
    with open(out, "rb") as f:
        (record,) = make_reader(f).iter_metadata()
    assert record.metadata["axes.v1"] == "along"


def test_an_unwritable_output_exits_1(tmp_path, capsys):
    inp = _write_simulated(tmp_path / "in.mcap")
    code = cli_main(["replay", str(inp), "--output", str(tmp_path / "missing" / "out.mcap")])
    err = capsys.readouterr().err
    assert code == 1 and "cannot write" in err and err.count("\n") == 1


def test_the_console_command_reports_in_one_line(tmp_path):
    inp = tmp_path / "in.mcap"
    inp.write_text("hello")
    command = [sys.executable, "-m", "adaptnav.apps.cli", "replay", str(inp), "-o", str(tmp_path / "o")]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=REPO,
                            env={"PYTHONPATH": str(REPO)})
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr == f"adaptnav replay: {inp}: not an MCAP file\n"


def test_a_progress_bar_is_drawn_on_the_given_stream_and_changes_nothing(clean_run, tmp_path):
    inp, out = clean_run
    stream = io.StringIO()
    (tmp_path / "engine.toml").write_text(CONFIG)
    from adaptnav.config import EngineConfig, with_adaptive_roles

    config = with_adaptive_roles(EngineConfig.from_toml(tmp_path / "engine.toml"))
    replay(inp, tmp_path / "drawn.mcap", config, progress=stream)
    assert (tmp_path / "drawn.mcap").read_bytes() == out.read_bytes()
    assert "replay: 100%" in stream.getvalue() and f"{len(list(read_recording(inp)))/1000:.2f}k/" in stream.getvalue()
