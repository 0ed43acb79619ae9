"""The live path over real Zenoh on loopback: a router daemon, a client sensor publisher, a client tool."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import zenoh
from contract import wire_contract_problems

from adaptnav.apps.replay import replay
from adaptnav.engine import Engine
from adaptnav.io.mcap.recording import RecordingWriter, read_recording, seconds_to_ns
from adaptnav.io.zenoh.config import (
    check_loopback_endpoint,
    client_config,
    open_session,
    peer_config,
    router_config,
)
from adaptnav.io.zenoh.daemon import Daemon
from adaptnav.io.zenoh.publisher import SimPublisher
from adaptnav.types import Command, SensorSample, Truth

REPO = Path(__file__).resolve().parents[1]


class Msg(NamedTuple):
    """Shaped like adaptnav.sim's SimMessage."""

    t: float
    vehicle: str
    topic_kind: str
    sensor: str | None
    payload: Any


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def sim_messages(n: int, vehicle: str = "v1", t0: float = 100.0, axes: int = 2, seed: int = 3) -> list[Msg]:
    """A vehicle at constant velocity seen by a position meter and, half a step later, a velocity meter."""
    rng = np.random.default_rng(seed)
    velocity = tuple(10.0 * (k + 1) for k in range(axes))
    out: list[Msg] = []
    for i in range(n):
        t = t0 + 0.1 * i
        position = tuple(v * (t - t0) for v in velocity)
        out.append(Msg(t, vehicle, "truth", None, Truth(t, position, velocity)))
        gps = tuple(p + 5.0 * rng.normal() for p in position)
        out.append(Msg(t, vehicle, "sensor", "gps", SensorSample(t, "position", gps, seq=i)))
        vel = tuple(v + 0.2 * rng.normal() for v in velocity)
        out.append(Msg(t + 0.05, vehicle, "sensor", "dvl", SensorSample(t + 0.05, "velocity", vel, seq=i)))
    return out


class Listener:
    """A client tool: collects every estimate, event and params message (thread-safe)."""

    def __init__(self, endpoint: str, prefix: str = "adaptnav") -> None:
        self.session = open_session(client_config(endpoint))
        self.prefix = prefix
        self.received: dict[str, list[tuple[str, dict[str, Any]]]] = {
            "estimate": [],
            "event": [],
            "params": [],
        }
        self._lock = threading.Lock()
        self._subs = [
            self.session.declare_subscriber(f"{prefix}/*/{kind}", self._collector(kind))
            for kind in self.received
        ]
        self.sync()  # afterwards the router has our subscriptions

    def _collector(self, kind: str) -> Callable[[zenoh.Sample], None]:
        def collect(sample: zenoh.Sample) -> None:
            assert sample.encoding == zenoh.Encoding.APPLICATION_JSON
            vehicle = str(sample.key_expr).split("/")[-2]
            with self._lock:
                self.received[kind].append((vehicle, json.loads(sample.payload.to_bytes())))

        return collect

    def messages(self, kind: str, vehicle: str | None = None) -> list[dict[str, Any]]:
        with self._lock:
            return [m for v, m in self.received[kind] if vehicle is None or v == vehicle]

    def wait_for(self, condition: Callable[[], bool], timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out; received { {k: len(v) for k, v in self.received.items()} }")
            time.sleep(0.02)

    def events(self, type_: str, sensor: str | None = None) -> list[dict[str, Any]]:
        return [
            e
            for e in self.messages("event")
            if e["type"] == type_ and (sensor is None or e["sensor"] == sensor)
        ]

    def sync(self) -> None:
        """A round trip through the daemon's worker: what it published before has arrived."""
        list(self.session.get(f"{self.prefix}/*/state", timeout=2.0))

    def close(self) -> None:
        self.session.close()

    def __enter__(self) -> Listener:
        return self

    def __exit__(self, *_exc: object) -> None:
        # Always close: a session with Python callbacks keeps a non-daemon thread that blocks exit.
        self.close()


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def daemon(endpoint: str) -> Iterator[Daemon]:
    with Daemon(Engine(), endpoint) as d:
        yield d


@pytest.fixture
def listener(daemon: Daemon, endpoint: str) -> Iterator[Listener]:
    with Listener(endpoint) as tool:
        yield tool


def _assert_well_formed(estimate: dict[str, Any], axes: int) -> None:
    for field in ("position", "velocity", "var_position", "var_velocity"):
        assert len(estimate[field]) == axes
        assert all(math.isfinite(x) for x in estimate[field])
    assert min(estimate["var_position"]) >= 0 and min(estimate["var_velocity"]) >= 0


def test_one_estimate_per_sample_with_matching_t(daemon: Daemon, listener: Listener, endpoint: str) -> None:
    messages = sim_messages(150)
    with SimPublisher(endpoint) as publisher:
        stats = publisher.publish(messages)
        assert (stats.samples, stats.truths) == (300, 150)
        listener.wait_for(lambda: len(listener.messages("estimate")) >= 300)
    time.sleep(0.2)  # nothing more may come
    estimates = listener.messages("estimate", "v1")
    sample_times = [m.t for m in messages if m.topic_kind == "sensor"]
    assert [e["t"] for e in estimates] == sample_times  # one each, in order, t bit-exact through JSON
    assert [e["seq"] for e in estimates] == sorted({e["seq"] for e in estimates})
    for estimate in estimates:
        _assert_well_formed(estimate, axes=2)
    # The filter converges on the truth: the last estimate is within 3 predicted sigmas.
    last, truth = estimates[-1], messages[-3].payload
    for k in range(2):
        err = last["position"][k] - (truth.position[k] + truth.velocity[k] * 0.05)
        assert err**2 < 9 * last["var_position"][k]
    assert listener.events("input_rejected") == []


def test_malformed_payloads_are_rejected_and_the_stream_goes_on(
    daemon: Daemon, listener: Listener, endpoint: str
) -> None:
    good = sim_messages(40, axes=1)
    first, second = good[:60], good[60:]
    bad_payloads = [
        b"\x00\xffgarbage",
        b'{"t": NaN, "kind": "position", "value": [1.0]}',
        b'{"t": 1e3, "kind": "position"}',
        b'{"t": 1e3, "kind": "sonar", "value": [1.0]}',
        b'{"t": 1e3, "kind": "position", "value": [1.0, 2.0]}',  # wrong axis count: the engine's check
        b'{"t": 1.0, "kind": "position", "value": [1.0]}',  # t before the sensor's previous sample
    ]
    with SimPublisher(endpoint) as publisher:
        publisher.publish(first)
        listener.wait_for(lambda: len(listener.messages("estimate")) == 40)
        for payload in bad_payloads:
            publisher.session.put("adaptnav/v1/sensor/gps", payload)
        publisher.session.put("adaptnav/v1/command", b'{"sensor": "gps"}')
        publisher.session.put("adaptnav/v1/sensor/gps 2", b'{"t": 1e3, "kind": "position", "value": [1.0]}')
        publisher.publish(second)
        listener.wait_for(lambda: len(listener.messages("estimate")) == 80)
    listener.wait_for(lambda: len(listener.events("input_rejected")) == len(bad_payloads) + 2)
    rejected = listener.events("input_rejected")
    # Different key expressions are delivered on different Zenoh threads: no order between them.
    assert sorted(e["sensor"] or "" for e in rejected) == ["", ""] + ["gps"] * len(bad_payloads)
    details = [e["detail"] for e in rejected if e["sensor"] == "gps"]  # one key: in publication order
    assert details[:4] == [
        "not JSON",
        "t not a finite number",
        "missing field 'value'",
        "unknown kind 'sonar'",
    ]
    assert "axes" in details[4] and "not after" in details[5]
    assert sorted(e["detail"] for e in rejected if e["sensor"] is None) == [
        "command: missing field 'type'", "sensor name 'gps 2' does not match [A-Za-z0-9_-]{1,64}"]
    assert sorted(e["code"] for e in rejected) == sorted(
        ["not_json", "bad_time", "missing_field", "unknown_kind", "axis_count", "not_increasing",
         "missing_field", "bad_name"])
    assert all(math.isfinite(e["t"]) for e in rejected)
    assert [e["t"] for e in listener.messages("estimate")] == [m.t for m in good if m.topic_kind == "sensor"]
    assert daemon.stats.errors == 0


def test_dropping_a_liveliness_token_gives_sensor_left(
    daemon: Daemon, listener: Listener, endpoint: str
) -> None:
    messages = sim_messages(20, axes=1)
    with SimPublisher(endpoint) as publisher:
        publisher.publish(messages)
        listener.wait_for(lambda: len(listener.messages("estimate")) == 40)
        assert listener.events("sensor_left") == []
        publisher.set_alive("v1", "dvl", False)
        listener.wait_for(lambda: len(listener.events("sensor_left")) == 1, timeout=3.0)
        assert listener.events("sensor_left", "dvl")[0]["t"] == messages[-1].t
        assert daemon.engine.state("v1")["sensors"]["dvl"]["alive"] is False
        # A process that ends (here: the publisher closing its session) loses all its tokens.
    listener.wait_for(lambda: len(listener.events("sensor_left", "gps")) == 1, timeout=3.0)


def test_a_silent_sensor_loses_its_token_until_it_is_back(
    daemon: Daemon, listener: Listener, endpoint: str
) -> None:
    messages = [m for m in sim_messages(60, axes=1) if not (m.sensor == "gps" and 102.0 <= m.t < 104.0)]
    with SimPublisher(endpoint, silence_periods=5.0) as publisher:
        stats = publisher.publish(messages)
        assert stats.tokens_dropped == 1
        listener.wait_for(lambda: len(listener.messages("estimate")) == stats.samples)

        def back_after_leaving() -> bool:
            kinds = [e["type"] for e in listener.messages("event") if e["sensor"] == "gps"]
            return "sensor_left" in kinds and "sensor_joined" in kinds[kinds.index("sensor_left") :]

        listener.wait_for(back_after_leaving, timeout=3.0)
        time.sleep(0.1)
        # The events are stamped with the estimator's time when it handles the token's change,
        # which lags a publisher that goes as fast as it can; only their order is certain.
        assert len(listener.events("sensor_left", "gps")) == 1
        assert listener.events("sensor_left", "dvl") == []


def test_sensor_off_command_drops_the_token(daemon: Daemon, listener: Listener, endpoint: str) -> None:
    messages = sim_messages(10, axes=1)
    messages.append(Msg(messages[-1].t + 0.01, "v1", "command", None, Command("sensor_off", "dvl")))
    with SimPublisher(endpoint) as publisher:
        stats = publisher.publish(messages)
        assert stats.commands == 1
        listener.wait_for(lambda: len(listener.events("sensor_left", "dvl")) == 1, timeout=3.0)
        structure = [e for e in listener.events("structure", "dvl") if "sensor_off" in e["detail"]]
        assert len(structure) == 1
        assert listener.events("sensor_left", "gps") == []


def test_state_queryable_answers_per_vehicle(daemon: Daemon, listener: Listener, endpoint: str) -> None:
    with SimPublisher(endpoint) as publisher:
        publisher.publish(sim_messages(10, vehicle="v1", axes=2))
        publisher.publish(sim_messages(5, vehicle="v2", axes=1, t0=7.0))
        listener.wait_for(lambda: len(listener.messages("estimate")) == 30)
    replies = list(listener.session.get("adaptnav/v1/state", timeout=2.0))
    assert len(replies) == 1 and replies[0].ok is not None
    assert replies[0].ok.encoding == zenoh.Encoding.APPLICATION_JSON
    state = json.loads(replies[0].ok.payload.to_bytes())
    assert state["known"] is True
    assert state["estimate"] == listener.messages("estimate", "v1")[-1]
    everyone = {
        str(r.ok.key_expr): json.loads(r.ok.payload.to_bytes())
        for r in listener.session.get("adaptnav/*/state")
    }
    assert set(everyone) == {"adaptnav/v1/state", "adaptnav/v2/state"}
    assert everyone["adaptnav/v2/state"]["estimate"]["t"] == pytest.approx(7.45)
    (unknown,) = listener.session.get("adaptnav/nobody/state", timeout=1.0)
    assert json.loads(unknown.ok.payload.to_bytes()) == {"vehicle": "nobody", "known": False, "daemon": "adaptnavd"}
    assert daemon.stats.queries >= 4


def test_recording_holds_inputs_and_outputs(endpoint: str, tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    messages = sim_messages(25, axes=1)
    with RecordingWriter(path) as recorder:
        with Daemon(Engine(), endpoint, recorder=recorder) as daemon:
            before = time.time_ns()
            with Listener(endpoint) as tool, SimPublisher(endpoint) as publisher:
                publisher.publish(messages)
                tool.wait_for(lambda: len(tool.messages("estimate")) == 50)
        assert daemon.stats.inputs == 50
    recorded = list(read_recording(path))
    by_topic: dict[str, list] = {}
    for message in recorded:
        by_topic.setdefault(message.topic, []).append(message)
    assert len(by_topic["adaptnav/v1/sensor/gps"]) == 25
    assert len(by_topic["adaptnav/v1/sensor/dvl"]) == 25
    assert len(by_topic["adaptnav/v1/estimate"]) == 50
    assert "adaptnav/v1/truth" not in by_topic  # the estimator never reads truth
    gps_times = [m.t for m in messages if m.sensor == "gps"]
    assert [m.publish_time_ns for m in by_topic["adaptnav/v1/sensor/gps"]] == [
        seconds_to_ns(t) for t in gps_times
    ]
    assert all(before <= m.log_time_ns <= time.time_ns() for m in recorded)  # receive time, wall clock
    estimates = [json.loads(m.data) for m in by_topic["adaptnav/v1/estimate"]]
    assert [seconds_to_ns(e["t"]) for e in estimates] == [
        m.publish_time_ns for m in by_topic["adaptnav/v1/estimate"]
    ]
    # and a live recording (log_time = receive time) replays offline within the contract
    replay(path, tmp_path / "replayed.mcap")
    assert wire_contract_problems(path, tmp_path / "replayed.mcap") == []


class _DrawnSamples:
    """Stands in for the Rerun logger: keeps what the daemon draws."""

    def __init__(self) -> None:
        self.samples: list[tuple[str, str, SensorSample]] = []
        self.outputs = 0

    def log_sample(self, vehicle: str, sensor: str, sample: SensorSample) -> None:
        self.samples.append((vehicle, sensor, sample))

    def log_outputs(self, outputs: list[Any]) -> None:
        self.outputs += len(outputs)

    def maybe_send(self) -> None:
        pass

    def flush(self) -> None:
        pass


def test_rerun_draws_each_estimated_sample_as_the_ingest_parsed_it(endpoint: str, monkeypatch) -> None:
    from adaptnav.wire import ingest

    parsed: list[bytes] = []
    parse_sample = ingest.parse_sample
    monkeypatch.setattr(ingest, "parse_sample", lambda data, limit: parsed.append(data) or parse_sample(data, limit))
    drawn = _DrawnSamples()
    payloads = [b'{"t":1.0,"kind":"position","value":[2.0],"seq":7}', b'{"t":2.0,"kind":"position","value":[3.0]}',
                b"junk", b'{"t":0.5,"kind":"position","value":[4.0]}']  # the last one goes back in time
    with Daemon(Engine(), endpoint, rerun=drawn) as daemon, Listener(endpoint) as tool:  # type: ignore[arg-type]
        for payload in payloads:
            tool.session.put("adaptnav/v1/sensor/gps", payload)
        tool.wait_for(lambda: len(tool.events("input_rejected")) == 2)
        assert daemon.stats.errors == 0
    assert drawn.samples == [("v1", "gps", SensorSample(1.0, "position", (2.0,), seq=7)),
                             ("v1", "gps", SensorSample(2.0, "position", (3.0,)))]
    assert parsed == payloads  # each payload decoded once, by the ingest
    assert drawn.outputs >= 4  # two estimates and two rejections at least


def test_extreme_times_never_put_nan_on_the_wire_nor_stop_the_worker(endpoint: str, tmp_path: Path) -> None:
    path = tmp_path / "extreme.mcap"
    extreme = [-5.0, 1e30]  # a time before the epoch, then an absurd jump
    with RecordingWriter(path) as recorder, Daemon(Engine(), endpoint, recorder=recorder) as daemon:
        with Listener(endpoint) as tool, SimPublisher(endpoint) as publisher:
            for t in extreme:
                publisher.session.put(
                    "adaptnav/odd/sensor/p", f'{{"t": {t}, "kind": "position", "value": 1.0}}'
                )
            publisher.publish(sim_messages(5, axes=1))
            tool.wait_for(lambda: len(tool.messages("estimate", "v1")) == 10)
            tool.sync()
            odd = (
                tool.messages("estimate", "odd")
                + tool.messages("event", "odd")
                + tool.messages("params", "odd")
            )
        assert daemon.stats.inputs == 12
    assert odd and all(math.isfinite(x) for m in odd for x in _numbers(m))
    recorded = [m for m in read_recording(path) if m.topic == "adaptnav/odd/sensor/p"]
    assert len(recorded) == 2
    assert recorded[0].publish_time_ns == recorded[0].log_time_ns  # no unsigned time for t < 0: receive time


def _numbers(message: object) -> Iterator[float]:
    if isinstance(message, bool | str) or message is None:
        return
    if isinstance(message, int | float):
        yield float(message)
    elif isinstance(message, dict):
        for value in message.values():
            yield from _numbers(value)
    elif isinstance(message, list):
        for value in message:
            yield from _numbers(value)


def test_configs_are_loopback_only() -> None:
    config = router_config("tcp/127.0.0.1:7447")
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    assert json.loads(config.get_json("transport/link/tx/lease")) == 1000
    assert json.loads(client_config("tcp/[::1]:7447").get_json("listen/endpoints")) == []
    peer = peer_config(listen=("tcp/127.0.0.1:0",), connect=("tcp/127.0.0.1:7447",))
    assert json.loads(peer.get_json("mode")) == "peer"
    assert json.loads(peer.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    for endpoint in (
        "tcp/0.0.0.0:7447",
        "tcp/[::]:7447",
        "udp/127.0.0.1:7447",
        "tcp/localhost:7447",
        "tcp/192.168.1.2:7447",
        "tcp/127.0.0.1:99999",
    ):
        with pytest.raises(ValueError, match="Zenoh endpoint"):
            check_loopback_endpoint(endpoint)


def test_port_in_use_fails_loudly(daemon: Daemon, endpoint: str) -> None:
    with pytest.raises(zenoh.ZError, match="in use"):
        Daemon(Engine(), endpoint).start()


def _serve(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(
        [sys.executable, "-m", "adaptnav.apps.cli", "serve", *args],
        cwd=REPO,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_ready(proc: subprocess.Popen[str]) -> list[str]:
    """The daemon's stderr lines up to its ready line (log lines may come before it)."""
    assert proc.stderr is not None
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if line.startswith("adaptnav serve: listening on"):
            return lines
    raise AssertionError(f"serve exited before it was ready: {''.join(lines)}")


def test_serve_stops_cleanly_on_sigterm(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    record = tmp_path / "served.mcap"
    proc = _serve("--listen", endpoint, "--record", str(record), "--rrd", str(tmp_path / "served.rrd"),
                  "--state-dir", str(tmp_path / "state"))
    try:
        wait_ready(proc)
        with Listener(endpoint) as tool, SimPublisher(endpoint) as publisher:
            publisher.publish(sim_messages(10, axes=1))
            tool.wait_for(lambda: len(tool.messages("estimate")) == 20)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
        proc.wait()
    topics = {m.topic for m in read_recording(record)}
    assert {"adaptnav/v1/sensor/gps", "adaptnav/v1/estimate", "adaptnav/v1/event"} <= topics
    assert (tmp_path / "served.rrd").stat().st_size > 0
    snapshot = json.loads((tmp_path / "state" / "adaptnavd.snapshot.json").read_text())
    assert list(snapshot["engine"]["vehicles"]) == ["v1"]  # the on-exit snapshot


def test_serve_refuses_a_public_endpoint_without_tls_or_authentication() -> None:
    proc = _serve("--listen", "tcp/0.0.0.0:7447", "--no-state")
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert err.strip().splitlines() == [
        "adaptnav serve: invalid option: Zenoh endpoint 'tcp/0.0.0.0:7447' is not a loopback TCP endpoint: "
        "listening off loopback needs tls/ endpoints or [security.auth] users_file"
    ]
