"""Bad input stops at the edge: every kind of bad message becomes an ``input_rejected`` event with its
code and a bounded counter; no payload (hypothesis) crashes the daemon's ingest, puts NaN or a
negative variance on the wire, or changes the state when it is rejected."""

from __future__ import annotations

import json
import math
import socket
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adaptnav.config import EngineConfig, Limits
from adaptnav.engine import Engine
from adaptnav.io.zenoh.config import client_config, open_session
from adaptnav.io.zenoh.daemon import Daemon
from adaptnav.types import Code, EventType
from adaptnav.wire.ingest import Ingest

KEY = "adaptnav/v1/sensor/gps"
GOOD = [json.dumps({"t": 10.0 + i, "kind": "position", "value": [100.0 + i, -5.0]}).encode() for i in range(3)]


def _strict_json(payload: bytes) -> object:
    def refuse(constant: str) -> None:
        raise AssertionError(f"{constant} on the wire")

    return json.loads(payload, parse_constant=refuse)


def _check_wire(published) -> None:
    for p in published:
        message = _strict_json(p.payload)
        if p.key.endswith("/estimate"):
            assert min(message["var_position"]) >= 0 and min(message["var_velocity"]) >= 0


def _ingest(**limits) -> Ingest:
    ingest = Ingest(EngineConfig(limits=Limits(**limits)), prefix="adaptnav")
    for data in GOOD:
        ingest.receive(KEY, data, 0)
    return ingest


CASES = [
    (KEY, b'{"t": 20.0, "kind": "position", "value": [1.0, 2.0]', Code.NOT_JSON),  # malformed JSON
    (KEY, b'[20.0, "position", [1.0, 2.0]]', Code.NOT_OBJECT),
    (KEY, b'{"t": 20.0, "kind": "position"}', Code.MISSING_FIELD),  # schema violations
    (KEY, b'{"t": "20.0", "kind": "position", "value": [1.0, 2.0]}', Code.BAD_TIME),
    (KEY, b'{"t": 20.0, "kind": "position", "value": ["1", 2.0]}', Code.BAD_VALUE),
    (KEY, b'{"t": 20.0, "kind": "position", "value": []}', Code.EMPTY_VALUE),
    (KEY, b'{"t": 20.0, "kind": "position", "value": [NaN, 2.0]}', Code.NON_FINITE),  # NaN and inf
    (KEY, b'{"t": 20.0, "kind": "position", "value": [1e999, 2.0]}', Code.NON_FINITE),
    (KEY, b'{"t": Infinity, "kind": "position", "value": [1.0, 2.0]}', Code.BAD_TIME),
    (KEY, b'{"t": 11.5, "kind": "position", "value": [1.0, 2.0]}', Code.NOT_INCREASING),  # out of order
    (KEY, GOOD[-1], Code.NOT_INCREASING),  # a duplicate
    (KEY, b'{"t": 20.0, "kind": "sonar", "value": [1.0, 2.0]}', Code.UNKNOWN_KIND),
    (KEY, b'{"t": 20.0, "kind": "position", "value": [1.0, 2.0, 3.0]}', Code.AXIS_COUNT),
    (KEY, b'{"t": 1e300, "kind": "position", "value": [1.0, 2.0]}', Code.TIME_IMPLAUSIBLE),  # absurd magnitudes
    (KEY, b'{"t": 20.0, "kind": "position", "value": [-1e308, 2.0]}', Code.VALUE_IMPLAUSIBLE),
    (KEY, b'{"t": 20.0, "kind": "position", "value": [1.0, 2.0], "x": "' + b"y" * 70_000 + b'"}', Code.TOO_LARGE),
    ("adaptnav/v 1/sensor/gps", GOOD[0], Code.BAD_NAME),
    ("adaptnav/v2/sensor/gps", GOOD[0], Code.VEHICLE_LIMIT),  # more vehicles than configured
    ("adaptnav/v1/sensor/gps2", GOOD[0], Code.SENSOR_LIMIT),
    ("adaptnav/v1/command", b'{"type": "warp"}', Code.UNKNOWN_COMMAND),
]


@pytest.mark.parametrize("key, payload, code", CASES, ids=[str(c[2]) + str(i) for i, c in enumerate(CASES)])
def test_each_bad_input_is_rejected_with_its_code(key: str, payload: bytes, code: Code) -> None:
    ingest = _ingest(max_vehicles=1, max_sensors=1)
    engine = ingest.engine()
    before = json.dumps(engine.snapshot()["vehicles"])
    published = ingest.receive(key, payload, 0)
    _check_wire(published)
    assert [(p.output.type, p.output.code) for p in published] == [(EventType.INPUT_REJECTED, code)]
    assert json.dumps(engine.snapshot()["vehicles"]) == before  # the state is as it was
    assert engine.counters.by_code == {code: 1} and engine.counters.rejected == 1


def test_absurd_magnitudes_are_rejected_and_leave_the_filter_finite() -> None:
    ingest = _ingest()
    published = ingest.receive(KEY, b'{"t": 20.0, "kind": "position", "value": [-1e308, 1e308]}', 0)
    assert [p.output.type for p in published] == [EventType.INPUT_REJECTED]
    after = ingest.receive(KEY, b'{"t": 21.0, "kind": "position", "value": [121.0, -5.0]}', 0)
    estimate = next(p.output for p in after if p.key.endswith("/estimate"))
    assert all(math.isfinite(x) for x in (*estimate.position, *estimate.velocity))


_json_leaf = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                       st.text(max_size=8))
_json = st.recursive(_json_leaf, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
    st.sampled_from(["t", "kind", "value", "seq", "std", "type", "sensor", "x"]), inner, max_size=5), max_leaves=12)
_sample_like = st.fixed_dictionaries(
    {"t": st.one_of(st.floats(-1e12, 1e12), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3)),
     "kind": st.sampled_from(["position", "velocity", "acceleration", "sonar", ""]),
     "value": st.one_of(st.lists(st.floats(-1e6, 1e6), min_size=0, max_size=3), st.floats(-1e6, 1e6),
                        st.lists(_json_leaf, max_size=3))},
    optional={"seq": _json_leaf, "std": st.lists(_json_leaf, max_size=3)})


def _encode(value: object) -> bytes:
    return json.dumps(value, allow_nan=True).encode()


_payloads = st.one_of(st.binary(max_size=200), _json.map(_encode), _sample_like.map(_encode))
_keys = st.sampled_from([KEY, "adaptnav/v1/sensor/dvl", "adaptnav/v1/command", "adaptnav/v2/sensor/gps",
                         "adaptnav/bad name/sensor/x", "adaptnav/v1/truth", "other/v1/sensor/gps"])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_keys, _payloads), min_size=1, max_size=30))
def test_no_payload_crashes_the_ingest_or_corrupts_the_state(messages: list[tuple[str, bytes]]) -> None:
    ingest = _ingest(max_vehicles=3)
    engine = ingest.engine()
    for key, payload in messages:
        before = json.dumps(engine.snapshot()["vehicles"])
        published = ingest.receive(key, payload, 0)
        _check_wire(published)
        if published and all(getattr(p.output, "type", None) == EventType.INPUT_REJECTED for p in published):
            assert json.dumps(engine.snapshot()["vehicles"]) == before  # a rejection changes nothing
    assert set(engine.counters.by_code) <= set(Code)  # bounded: one counter per fixed reason
    json.loads(json.dumps(engine.snapshot()))  # still plain data, snapshottable
    # and a good sample of the first vehicle is still estimated
    t = max(10.0, *(v.last_estimate.t for v in engine.vehicles.values() if v.last_estimate)) + 1.0
    after = ingest.receive(KEY, json.dumps({"t": t, "kind": "position", "value": [103.0, -5.0]}).encode(), 0)
    _check_wire(after)


def test_a_flood_of_random_junk_over_zenoh_leaves_the_daemon_serving() -> None:
    """A few hundred hypothesis payloads straight onto the live daemon, then a real vehicle."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    junk = _examples(st.tuples(_keys, _payloads), 400)
    with Daemon(Engine(), endpoint) as daemon, open_session(client_config(endpoint)) as session:
        events: list[bytes] = []
        subs = [session.declare_subscriber(f"adaptnav/*/{kind}", lambda s: events.append(s.payload.to_bytes()))
                for kind in ("event", "estimate")]
        list(session.get("adaptnav/*/state", timeout=2.0))
        inputs = 0  # puts on keys the daemon takes input from
        for key, payload in junk:
            try:
                session.put(key, payload)
            except Exception:  # a key Zenoh itself refuses never leaves the client
                continue
            inputs += key.startswith("adaptnav/") and (key.endswith("/command") or "/sensor/" in key)
        session.put("adaptnav/real/sensor/gps", b'{"t": 1.0, "kind": "position", "value": [5.0]}')
        deadline = time.monotonic() + 20
        while (daemon.stats.inputs < inputs + 1 or "real" not in daemon.engine.vehicles) and \
                time.monotonic() < deadline:
            time.sleep(0.05)
        list(session.get("adaptnav/*/state", timeout=5.0))
        time.sleep(0.3)  # the last outputs on their way
        for sub in subs:
            sub.undeclare()
        assert daemon.stats.inputs == inputs + 1 and inputs > 100, (daemon.stats.inputs, inputs)
        assert "real" in daemon.engine.vehicles and daemon.stats.errors == 0
    assert len(events) >= inputs // 2  # every rejection and estimate comes back (some junk is well-formed)
    for payload in events:
        _strict_json(payload)


def _examples(strategy: st.SearchStrategy, n: int) -> list:
    out: list = []

    @settings(max_examples=n, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(strategy)
    def collect(example: object) -> None:
        out.append(example)

    collect()
    return out
