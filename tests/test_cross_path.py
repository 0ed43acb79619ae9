"""The same recording through offline replay and through the daemon over Zenoh on loopback gives the
same estimates, parameter reports and events: both paths share one ingest."""

from __future__ import annotations

import json
import socket
import threading
import time

from contract import _messages, record_scenario, write_raw

from adaptnav.apps.replay import replay
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import read_recording
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon

# Inputs the daemon and replay must turn into the same input_rejected events, on top of the salt.
EXTRA = [
    ("adaptnav/v1/sensor/radio", b'{"t":"12.5","kind":"position","value":[1,2]}'),
    ("adaptnav/v1/sensor/bad name", b'{"t":12.6,"kind":"position","value":[1,2]}'),
    ("adaptnav/no such vehicle!/sensor/radio", b'{"t":12.7,"kind":"position","value":[1,2]}'),
    ("adaptnav/v1/command", b'{"type":"sensor_off","sensor":"doppler","t":20.0}'),
    ("adaptnav/v1/command", b'{"type":"warp"}'),
    ("adaptnav/v1/command", b'{"type":"sensor_on","sensor":"doppler","t":30.0}'),
    ("adaptnav/v1/sensor/radio", b'{"t":1e308,"kind":"position","value":[1,2]}'),
]


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _inputs(path):
    """The sensor and command messages of a recording in log-time order, with the extra ones mixed in."""
    rows = [(m.topic, m.data) for m in read_recording(path)
            if m.topic.rsplit("/", 2)[-2] == "sensor" or m.topic.endswith("/command")]
    for i, row in enumerate(EXTRA):
        rows.insert(len(rows) * (i + 1) // (len(EXTRA) + 1), row)
    return rows


OUTPUT_KINDS = ("estimate", "params", "event")


def _by_key(rows):
    """The payloads of each output key, in order (Zenoh keeps the order per key, not across keys)."""
    out: dict[str, list] = {}
    for key, data in rows:
        if key.rsplit("/", 1)[-1] in OUTPUT_KINDS:
            out.setdefault(key, []).append(json.loads(data))
    return out


def test_replay_and_the_daemon_give_the_same_outputs(tmp_path):
    recorded = tmp_path / "sim.mcap"
    record_scenario(recorded, "aircraft_pos_vel", salted=True)
    inputs = _inputs(recorded)
    # offline: the inputs as one recording (log time = their order), replayed
    offline_in = write_raw(tmp_path / "in.mcap", [(key, i, data) for i, (key, data) in enumerate(inputs)])
    replay(offline_in, tmp_path / "out.mcap")
    offline = _by_key((key, data) for key, _, data in _messages(tmp_path / "out.mcap"))

    # live: the same bytes put one by one on Zenoh, each followed by a round trip through the daemon
    endpoint = _free_endpoint()
    live: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def collect(sample):
        with lock:
            live.append((str(sample.key_expr), sample.payload.to_bytes()))

    with Daemon(Engine(), endpoint), open_session(client_config(endpoint)) as session:
        subscriber = session.declare_subscriber("adaptnav/**", collect)
        list(session.get("adaptnav/*/state", timeout=2.0))
        for key, data in inputs:
            session.put(key, data)
            list(session.get("adaptnav/*/state", timeout=5.0))
        expected = sum(map(len, offline.values()))
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:  # the last outputs may still be on their way
            with lock:
                if sum(map(len, _by_key(live).values())) >= expected:
                    break
            time.sleep(0.05)
        subscriber.undeclare()
    with lock:
        online = _by_key(live)

    assert sum(len(v) for k, v in offline.items() if k.endswith("/estimate")) > 1000
    assert online.keys() == offline.keys()
    for key in offline:
        assert online[key] == offline[key], key
    rejected = [e for k, es in online.items() if k.endswith("/event") for e in es if e["type"] == "input_rejected"]
    assert {e["code"] for e in rejected} >= {"bad_time", "bad_name", "unknown_command", "time_implausible",
                                              "non_finite", "not_json", "missing_field", "unknown_kind"}
