"""Fuzz: about a hundred kinds of absurd input, on the wire and in the snapshot file, mixed by hypothesis
into a healthy stream. No exception escapes; every absurd message gets events with a code (one line
each) or, when it happens to be well-formed, its estimate; a damaged snapshot costs at most the damaged
vehicle its state (one line in the log, with a code), never the daemon's start; and the healthy stream
goes on with one estimate per sample and its ``seq`` in order."""

from __future__ import annotations

import copy
import json
import logging
import math
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adaptnav.config import EngineConfig, Limits
from adaptnav.engine import Engine
from adaptnav.io.statestore import FORMAT, VERSION, SnapshotStore
from adaptnav.io.zenoh.daemon import Daemon, DaemonOptions
from adaptnav.models.params import SensorParams
from adaptnav.types import Code, Estimate, Event
from adaptnav.wire.ingest import Ingest

CONFIG = EngineConfig(sensors={"gps": SensorParams(kind="position", sigma2=25.0, B2=100.0, period=0.1),
                               "dvl": SensorParams(kind="velocity", sigma2=0.04, period=0.1)},
                      limits=Limits(max_vehicles=8, max_sensors=4))
NS = 1_000_000_000
T0 = 1000.0


def _good(vehicle: str, i: int) -> tuple[str, bytes, int]:
    """Sample ``i`` of a healthy vehicle at 10 m/s (position and velocity alternately), at its receive time."""
    t = T0 + 0.05 * i
    noise = ((i * 7919) % 13 - 6) / 3.0
    if i % 2 == 0:
        key, payload = "gps", {"t": t, "kind": "position", "value": [10.0 * (t - T0) + noise, -noise], "seq": i // 2}
    else:
        key, payload = "dvl", {"t": t, "kind": "velocity", "value": [10.0 + noise / 10, 0.0], "seq": i // 2}
    return f"adaptnav/{vehicle}/sensor/{key}", json.dumps(payload).encode(), int(NS * t)


# absurd messages: (key, payload) --------------------------------------------------------------------------

S = "adaptnav/junk/sensor/gps"
H = "adaptnav/v1/sensor/gps"  # the healthy vehicle's own sensor: junk there must not cost it anything
C = "adaptnav/v1/command"


def _j(**fields: object) -> bytes:
    return json.dumps(fields, allow_nan=True).encode()


def _deep(depth: int, open_: str = "[", close: str = "]") -> bytes:
    return (open_ * depth + "1" + close * depth).encode()


ABSURD: list[tuple[str, bytes]] = [
    # not JSON, or not an object
    (S, b""), (S, b"\x00"), (S, b"{"), (S, b"}"), (S, b"nul"), (S, b"\xff\xfe\xfa"), (S, b"[]"), (S, b"123"),
    (S, b'"text"'), (S, b"null"), (S, b"true"), (H, b'{"t": 1.0, "kind": "position", "value": [1.0, 2.0]'),
    # wrong types
    (S, _j(t="1.0", kind="position", value=[1.0, 2.0])), (S, _j(t=True, kind="position", value=[1.0, 2.0])),
    (S, _j(t=None, kind="position", value=[1.0, 2.0])), (S, _j(t=[1.0], kind="position", value=[1.0, 2.0])),
    (S, _j(t={"s": 1}, kind="position", value=[1.0, 2.0])), (S, _j(t=1.0, kind=3, value=[1.0, 2.0])),
    (S, _j(t=1.0, kind=None, value=[1.0, 2.0])), (S, _j(t=1.0, kind="position", value="1.0")),
    (S, _j(t=1.0, kind="position", value={"x": 1.0})), (S, _j(t=1.0, kind="position", value=[[1.0], [2.0]])),
    (S, _j(t=1.0, kind="position", value=[True, False])), (S, _j(t=1.0, kind="position", value=None)),
    (S, _j(t=1.0, kind="sonar", value=[1.0, 2.0])), (S, _j(t=1.0, kind="", value=[1.0, 2.0])),
    (H, _j(t=T0 + 100.0, kind="position\u0000", value=[1.0, 2.0])),
    # absurd numbers
    (S, b'{"t": NaN, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": Infinity, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": -Infinity, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": 1e309, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": 1e308, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": -1e308, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": 5e-324, "kind": "position", "value": [1.0, 2.0]}'),
    (S, b'{"t": 1.0, "kind": "position", "value": [1e309, 2.0]}'),
    (S, b'{"t": 1.0, "kind": "position", "value": [NaN, 2.0]}'),
    (S, b'{"t": 1.0, "kind": "position", "value": [1e300, -1e300]}'),
    (S, b'{"t": 1.0, "kind": "velocity", "value": [1e7, 0.0]}'),
    (S, b'{"t": 1.0, "kind": "position", "value": [1' + b"0" * 400 + b', 2.0]}'),
    (S, b'{"t": 1' + b"0" * 400 + b', "kind": "position", "value": [1.0, 2.0]}'),
    (H, b'{"t": 1e11, "kind": "position", "value": [1.0, 2.0]}'),
    (S, _j(t=1.0, kind="position", value=[])), (S, b"{}"),
    # optional fields gone wrong (dropped, never the sample)
    (H, _j(t=T0 + 200.0, kind="position", value=[1.0, 2.0], seq="7")),
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0], seq=-5)),
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0], seq=10**30)),
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0], std=[-1.0, 2.0])),
    (S, b'{"t": 1.0, "kind": "position", "value": [1.0, 2.0], "std": [NaN, 1.0]}'),
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0], std="wide")),
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0], std=[1.0, 2.0, 3.0, 4.0])),
    # axes
    (S, _j(t=1.0, kind="position", value=[1.0] * 65)), (S, _j(t=1.0, kind="position", value=[1.0] * 1000)),
    (H, _j(t=T0 + 300.0, kind="position", value=[1.0, 2.0, 3.0])), (H, _j(t=T0 + 300.0, kind="position", value=[1.0])),
    # time against the healthy sensor's
    (H, _j(t=T0, kind="position", value=[0.0, 0.0])), (H, _j(t=T0 - 50.0, kind="position", value=[0.0, 0.0])),
    (H, _j(t=T0 + 3000.0, kind="position", value=[0.0, 0.0])),
    (H, _j(t=T0 + 3e6, kind="position", value=[0.0, 0.0])),
    (H, _j(t=-T0, kind="position", value=[0.0, 0.0])),
    # sizes and nesting
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0], pad="x" * 70_000)), (S, _deep(10_000)),
    (S, _deep(10_000, '{"a":', "}")), (S, b'{"t": 1.0, "kind": "position", "value": ' + _deep(5000) + b"}"),
    # encodings and duplicates
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0]).decode().encode("utf-16")),
    (S, _j(t=1.0, kind="position", value=[1.0, 2.0]).decode().encode("utf-32")),
    (S, b"\xef\xbb\xbf" + _j(t=1.0, kind="position", value=[1.0, 2.0])),
    (S, b'{"t": 1.0, "kind": "posi\xfftion", "value": [1.0, 2.0]}'),
    (H, b'{"t": 1.0, "t": 1e308, "kind": "position", "value": [1.0, 2.0]}'),
    # commands
    (C, _j(type="warp")), (C, _j(type=None)), (C, _j(type="sensor_on")), (C, _j(type="sensor_off", sensor="x" * 1000)),
    (C, b'{"type": "sensor_on", "sensor": "gps", "t": NaN}'), (C, b"[1, 2]"), (C, _deep(10_000)),
    (C, _j(type="sensor_off", sensor=7)), ("adaptnav/nobody/command", _j(type="sensor_off", sensor="gps")),
    # keys
    ("adaptnav/bad name/sensor/gps", _j(t=1.0, kind="position", value=[1.0])),
    ("adaptnav/v1/sensor/bad name", _j(t=1.0, kind="position", value=[1.0, 2.0])),
    ("adaptnav/" + "v" * 1000 + "/sensor/gps", _j(t=1.0, kind="position", value=[1.0])),
    ("adaptnav/vé/sensor/gps", _j(t=1.0, kind="position", value=[1.0])),
    ("adaptnav/v1/truth", _j(t=1.0, position=[1.0], velocity=[1.0])), ("adaptnav/v1/foo", b"x"),
    ("other/v1/sensor/gps", _j(t=1.0, kind="position", value=[1.0])),
    ("adaptnav/v1/sensor/s2", _j(t=T0 + 1.0, kind="position", value=[1.0, 2.0])),  # sensors beyond the limit
    ("adaptnav/v1/sensor/s3", _j(t=T0 + 1.0, kind="position", value=[1.0, 2.0])),
    ("adaptnav/v1/sensor/s4", _j(t=T0 + 1.0, kind="position", value=[1.0, 2.0])),
]

_payload_noise = st.one_of(
    st.binary(max_size=64),
    st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
                 lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
                     st.sampled_from(["t", "kind", "value", "seq", "std", "type", "sensor"]), inner, max_size=5),
                 max_leaves=10).map(lambda v: json.dumps(v, allow_nan=True).encode()))
_messages = st.lists(st.one_of(st.sampled_from(ABSURD), st.tuples(st.sampled_from([S, H, C]), _payload_noise)),
                     min_size=1, max_size=12)


def _check_outputs(published: list, where: str) -> None:
    for p in published:
        out = p.output
        if type(out) is Event:
            assert out.code in set(Code) and "\n" not in out.detail, (where, out)
        elif type(out) is Estimate:
            assert all(math.isfinite(x) for x in (*out.position, *out.velocity)), (where, out)
            assert min(*out.var_position, *out.var_velocity) >= 0.0, (where, out)
        json.loads(p.payload, parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(f"{c} on the wire")))


@settings(max_examples=60, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck))
@given(_messages, st.lists(st.integers(1, 40), min_size=1, max_size=12))
def test_absurd_messages_in_a_healthy_stream_each_get_a_code_and_cost_the_stream_nothing(messages, where) -> None:
    """(After the stream's first sample: what comes before any is accepted is in test_service_hostile.)"""
    ingest = Ingest(CONFIG, prefix="adaptnav")
    at = sorted(where)
    good_estimates: list[Estimate] = []
    absurd = iter(messages)
    for i in range(40):
        while at and at[0] == i:
            at.pop(0)
            item = next(absurd, None)
            if item is None:
                continue
            key, payload = item
            published = ingest.receive(key, payload, int(NS * (T0 + 0.05 * i)))  # never raises
            _check_outputs(published, repr(item)[:200])
            is_estimate = [type(p.output) is Estimate for p in published]
            assert any(is_estimate) or all(type(p.output) is Event for p in published)
        published = ingest.receive(*_good("v1", i))
        _check_outputs(published, f"good sample {i}")
        estimates = [p.output for p in published if type(p.output) is Estimate and p.output.vehicle == "v1"]
        assert len(estimates) == 1, (i, published)  # every healthy sample has its estimate
        good_estimates += estimates
    seqs = [e.seq for e in good_estimates]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert ingest.stats.errors == 0  # no message made the ingest raise inside


# damaged snapshot files ---------------------------------------------------------------------------------

def _base_snapshot() -> dict:
    engine = Engine(CONFIG)
    ingest = Ingest(prefix="adaptnav", engine=engine)
    for i in range(60):
        for vehicle in ("v1", "v2"):
            ingest.receive(*_good(vehicle, i))
    return json.loads(json.dumps(engine.snapshot(history=True)))


BASE = _base_snapshot()
Damage = Callable[[dict], object]


def _set(path: str, value: object) -> Damage:
    """Set the field at ``path`` (dots; numbers index lists) of vehicle v1's snapshot, or of the engine's."""
    def damage(engine: dict) -> None:
        parts = path.split(".")
        node: object = engine if parts[0] in ("clock", "jumps", "pending", "counters", "vehicles", "version") \
            else engine["vehicles"]["v1"]
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node[part]  # type: ignore[index]
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value  # type: ignore[index]
    return damage


def _matrix(field: str, change: Callable[[list], list]) -> Damage:
    def damage(engine: dict) -> None:
        f = engine["vehicles"]["v1"]["bank"]["filters"][0]
        f[field] = change(f[field])
    return damage


def _p_not_psd(P: list) -> list:
    P[0][1] = P[1][0] = 10.0 * math.sqrt(abs(P[0][0] * P[1][1])) + 1.0
    return P


DAMAGES: dict[str, Damage | bytes] = {
    "empty": b"", "binary": b"\x00\xff\x13\x37", "truncated": b'{"format": "adaptnav-daemon-snapshot", "vers',
    "deep": b"[" * 200_000, "deep_object": b'{"a":' * 100_000, "not_an_object": b"[1, 2, 3]", "null": b"null",
    "other_format": b'{"format": "something-else", "version": 1}',
    "engine_missing": lambda e: "drop engine", "engine_null": lambda e: "engine null",
    "engine_version": _set("version", 99), "vehicles_list": _set("vehicles", [1, 2]),
    "clock_garbage": _set("clock", {"v1": "soon"}), "counters_garbage": _set("counters", {"accepted": "many"}),
    "pending_garbage": _set("pending", [[1]]),
    "vehicle_null": lambda e: e["vehicles"].__setitem__("v1", None),
    "vehicle_text": lambda e: e["vehicles"].__setitem__("v1", "v1"),
    "vehicle_no_bank": lambda e: e["vehicles"]["v1"].pop("bank"),
    "axes_zero": _set("axes", 0), "axes_huge": _set("axes", 10_000), "axes_text": _set("axes", "2"),
    "name_other": _set("name", "v9"), "version_other": _set("version", 7),
    "params_negative": lambda e: e["vehicles"]["v1"]["params"]["motion"][0].__setitem__("C2", -1.0),
    "params_nan": lambda e: e["vehicles"]["v1"]["params"]["motion"][0].__setitem__("beta", math.nan),
    "params_missing": lambda e: e["vehicles"]["v1"].pop("params"),
    "filters_empty": lambda e: e["vehicles"]["v1"]["bank"].__setitem__("filters", []),
    "groups_garbage": lambda e: e["vehicles"]["v1"]["bank"].__setitem__("groups", [[0, 1, 2, 3]]),
    "x_nan": _matrix("x", lambda x: [[math.nan] * len(r) for r in x]),
    "x_inf": _matrix("x", lambda x: [[math.inf] * len(r) for r in x]),
    "x_short": _matrix("x", lambda x: x[:-1]), "x_narrow": _matrix("x", lambda x: [r[:1] for r in x]),
    "x_text": _matrix("x", lambda x: "x"),
    "P_nan": _matrix("P", lambda P: [[math.nan] * len(r) for r in P]),
    "P_negative": _matrix("P", lambda P: [[-abs(v) for v in r] for r in P]),
    "P_asymmetric": _matrix("P", lambda P: [[v + (i > j) * 1e3 for j, v in enumerate(r)] for i, r in enumerate(P)]),
    "P_not_psd": _matrix("P", _p_not_psd), "P_wrong_shape": _matrix("P", lambda P: [r[:-1] for r in P]),
    "P_nested": _matrix("P", lambda P: [[[v] for v in r] for r in P]),
    "Pinf_garbage": _matrix("Pinf", lambda P: [[math.nan]]),
    "diffuse_rank_text": _matrix("diffuse_rank", lambda r: "all"),
    "history_garbage": lambda e: e["vehicles"]["v1"]["history"].__setitem__("entries", [{"t": "x"}]),
    "history_floor_nan": lambda e: e["vehicles"]["v1"]["history"].__setitem__("floor", math.nan),
    "kept_P_negative": lambda e: [m.__setitem__("P", [[-abs(v) for v in r] for r in m["P"]])
                                  for entry in e["vehicles"]["v1"]["history"]["entries"]
                                  for m in entry.get("mark", {}).get("filters", [])],
    "seq_negative": _set("seq", -3), "seq_text": _set("seq", "12"), "seq_float": _set("seq", 1.5),
    "last_estimate_nan": lambda e: e["vehicles"]["v1"]["last_estimate"].__setitem__("var_position", [math.nan] * 2),
    "last_estimate_negative": lambda e: e["vehicles"]["v1"]["last_estimate"].__setitem__("var_position", [-1.0] * 2),
    "tuner_garbage": _set("tuner", {"nonsense": True}), "policy_garbage": _set("policy", [1, 2]),
    "indicator_garbage": _set("indicator", "honest"), "presence_garbage": _set("presence", {"tracks": 5}),
}


def _write(daemon: Daemon, damage: Damage | bytes) -> None:
    store = daemon.options.snapshots
    assert store is not None
    if isinstance(damage, bytes):
        store.path.write_bytes(damage)
        return
    engine = copy.deepcopy(BASE)
    envelope: dict = {"format": FORMAT, "version": VERSION, **daemon._identity(), "written_unix": time.time(),
                      "stats": {}, "engine": engine}
    said = damage(engine)
    if said == "drop engine":
        del envelope["engine"]
    elif said == "engine null":
        envelope["engine"] = None
    store.path.write_text(json.dumps(envelope, allow_nan=True))


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


ENDPOINT = _endpoint()


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@pytest.mark.parametrize("kind", sorted(DAMAGES))
def test_a_damaged_snapshot_costs_at_most_the_damaged_vehicle_its_state(kind: str) -> None:
    _resume_and_go_on(DAMAGES[kind], kind)


def _leaves(node: object, path: tuple = ()) -> list[tuple]:
    """The paths of every number, string, boolean and null in a snapshot (lists and dicts walked)."""
    if isinstance(node, dict):
        return [leaf for k, v in node.items() for leaf in _leaves(v, (*path, k))]
    if isinstance(node, list):
        return [leaf for i, v in enumerate(node) for leaf in _leaves(v, (*path, i))]
    return [path]


V1_LEAVES = _leaves(BASE["vehicles"]["v1"])
_absurd_values = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e308, -1e308, 10**30, -7,
                                            None, True, "", "x", [], {}, [[1.0]], {"a": 1}]),
                           st.floats(), st.integers(), st.text(max_size=4))


@settings(max_examples=80, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(st.lists(st.tuples(st.sampled_from(V1_LEAVES), _absurd_values), min_size=1, max_size=4))
def test_a_snapshot_with_random_absurd_values_costs_at_most_the_damaged_vehicle_its_state(changes) -> None:
    def damage(engine: dict) -> None:
        for path, value in changes:
            node = engine["vehicles"]["v1"]
            for part in path[:-1]:
                node = node[part]
            node[path[-1]] = value

    _resume_and_go_on(damage, repr(changes)[:300])


def _resume_and_go_on(damage: Damage | bytes, kind: str) -> None:
    """Resume a daemon from a snapshot of v1 (damaged) and v2 (healthy); both must go on."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        daemon = Daemon(Engine(CONFIG), ENDPOINT, options=DaemonOptions(snapshots=SnapshotStore(Path(tmp), "d1"),
                                                                        health_interval_s=None))
        _write(daemon, damage)
        lines = _Lines()
        logging.getLogger("adaptnav").addHandler(lines)
        try:
            daemon._resume()  # never raises
        finally:
            logging.getLogger("adaptnav").removeHandler(lines)
        assert all(r.exc_info is None and "\n" not in r.getMessage() for r in lines.records), kind  # one line each
        if "v1" not in daemon.engine.vehicles:  # not resumed: said why, with the code
            assert any("snapshot_rejected" in r.getMessage() for r in lines.records), kind
        if "v2" in daemon.engine.vehicles:  # the healthy vehicle resumed as it was
            assert daemon.engine.vehicles["v2"].seq == BASE["vehicles"]["v2"]["seq"], kind
        for vehicle in ("v1", "v2"):  # and both go on: an estimate per sample, honest variances, seq in order
            seqs = []
            for i in range(60, 64):
                published = daemon.ingest.receive(*_good(vehicle, i))
                _check_outputs(published, kind)
                seqs += [p.output.seq for p in published if type(p.output) is Estimate]
            assert len(seqs) == 4 and seqs == sorted(seqs) and len(set(seqs)) == 4, (kind, vehicle, seqs)
            if vehicle == "v2" and "v2" in daemon.engine.vehicles and daemon.stats.resumed_vehicles:
                assert seqs[0] == BASE["vehicles"]["v2"]["seq"] + 1, kind
