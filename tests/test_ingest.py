"""The one ingest: routing, bounded state whatever the input, engines per prefix, idle vehicles."""

import json

from adaptnav.config import EngineConfig
from adaptnav.types import SensorSample
from adaptnav.wire.ingest import MAX_PREFIXES, MAX_ROUTES, Ingest, ParsedSample

SAMPLE = b'{"t":%d,"kind":"position","value":[1.5]}'


def _codes(published):
    return [json.loads(p.payload).get("code") for p in published if p.key.endswith("/event")]


def test_ten_thousand_junk_vehicle_names_leave_nothing_behind():
    ingest = Ingest()
    for i in range(10_000):
        out = ingest.receive(f"adaptnav/junk{i}/sensor/gps", b'{"t":"x","kind":"position","value":[1]}', i)
        assert _codes(out) == ["bad_time"]
        ingest.receive(f"adaptnav/bad name {i}/sensor/gps", SAMPLE % i, i)
    engine = ingest.engine("adaptnav")
    assert engine.vehicles == {} and len(ingest._routes) <= MAX_ROUTES and ingest._last_seen == {}
    assert engine.counters.by_code == {"bad_time": 10_000, "bad_name": 10_000}


def test_a_badly_named_vehicle_gets_its_rejections_on_its_own_event_key():
    (event,) = Ingest().receive("adaptnav/v 1/sensor/gps", SAMPLE % 1, 0)
    assert event.key == "adaptnav/v 1/event" and json.loads(event.payload)["code"] == "bad_name"


def test_each_prefix_has_an_engine_of_its_own_and_prefixes_are_bounded():
    ingest = Ingest()
    a = ingest.receive("fleet-a/v1/sensor/gps", SAMPLE % 1, 0)
    b = ingest.receive("fleet-b/v1/sensor/gps", SAMPLE % 1, 0)
    assert [p.key for p in a if p.key.endswith("estimate")] == ["fleet-a/v1/estimate"]
    assert [p.key for p in b if p.key.endswith("estimate")] == ["fleet-b/v1/estimate"]
    assert ingest.engine("fleet-a") is not ingest.engine("fleet-b")
    for i in range(2 * MAX_PREFIXES):
        ingest.receive(f"p{i}/v1/sensor/gps", SAMPLE % 1, 0)
    assert len(ingest.engines) == MAX_PREFIXES


def test_a_fixed_prefix_ignores_every_other_and_keys_that_are_not_inputs():
    ingest = Ingest(prefix="adaptnav")
    for key in ("other/v1/sensor/gps", "adaptnav/v1/truth", "adaptnav/v1/estimate", "adaptnav/v1/sensor",
                "adaptnav/**", "x"):
        assert ingest.receive(key, SAMPLE % 1, 0) == []
    assert ingest.stats.ignored == 6 and ingest.stats.messages == 6


def test_idle_vehicles_are_released_by_receive_time():
    ingest = Ingest(EngineConfig(), idle_release_s=60.0)
    ingest.receive("adaptnav/v1/sensor/gps", SAMPLE % 1, 0)
    ingest.receive("adaptnav/v2/sensor/gps", SAMPLE % 1, 50 * 10**9)
    assert ingest.release_idle(70 * 10**9) == [("adaptnav", "v1")]
    assert set(ingest.engine().vehicles) == {"v2"}
    out = ingest.receive("adaptnav/v1/sensor/gps", SAMPLE % 2, 71 * 10**9)  # it starts afresh
    assert any(json.loads(p.payload).get("code") == "first_sample" for p in out)


def test_lost_samples_are_an_alarm_with_their_count():
    ingest = Ingest()
    key = "adaptnav/v1/sensor/gps"
    codes = []
    for seq in (0, 1, 2, 5, 6, 1, 2):
        out = ingest.receive(key, b'{"t":%d,"kind":"position","value":[1.5],"seq":%d}' % (10 + len(codes), seq), 0)
        codes.append([json.loads(p.payload) for p in out if p.key.endswith("/event")])
    gaps = [e for es in codes for e in es if e["code"] == "seq_gap"]
    assert len(gaps) == 1 and gaps[0]["evidence"] == {"lost": 2, "after_seq": 2, "before_seq": 5}
    assert gaps[0]["type"] == "alarm" and gaps[0]["sensor"] == "gps"


def _seq_sample(t: int, seq: int) -> bytes:
    return b'{"t":%d,"kind":"position","value":[1.5],"seq":%d}' % (t, seq)


def test_seq_gaps_are_counted_once_and_only_between_accepted_samples():
    ingest = Ingest()
    key = "adaptnav/v1/sensor/gps"
    evidence = []
    for t, seq in enumerate((0, 1, 2, 7, 8, 8, 3, 4, 10)):
        out = ingest.receive(key, _seq_sample(10 + t, seq), 0)
        evidence += [json.loads(p.payload)["evidence"] for p in out if json.loads(p.payload).get("code") == "seq_gap"]
    assert evidence == [{"lost": 4, "after_seq": 2, "before_seq": 7}, {"lost": 5, "after_seq": 4, "before_seq": 10}]
    assert ingest.stats.lost_samples == 9  # a seq that goes back (a restarted publisher) starts the count again
    # neither a payload that is not a sample nor a sample the engine refuses (t not increasing) moves the count
    ingest.receive(key, b"not json", 0)
    assert _codes(ingest.receive(key, _seq_sample(5, 30), 0)) == ["not_increasing"]
    ingest.receive(key, _seq_sample(30, 11), 0)
    assert ingest.stats.lost_samples == 9


def test_samples_the_daemon_shed_are_not_counted_lost():
    ingest = Ingest()
    key = "adaptnav/v1/sensor/gps"
    ingest.receive(key, _seq_sample(10, 4), 0)
    ingest.shed(key, [5, 6])
    (gap,) = [json.loads(p.payload) for p in ingest.receive(key, _seq_sample(11, 8), 0) if p.key.endswith("/event")]
    assert gap["evidence"] == {"lost": 1, "after_seq": 4, "before_seq": 8, "shed": 2}
    assert ingest.stats.lost_samples == 1
    ingest.shed(key, [9])
    assert _codes(ingest.receive(key, _seq_sample(12, 10), 0)) == [] and ingest.stats.lost_samples == 1


def test_the_samples_as_parsed_are_handed_back_one_per_message():
    ingest = Ingest()
    samples = []
    ingest.receive_many([("adaptnav/v1/sensor/gps", _seq_sample(10, 3), 0), ("adaptnav/v1/truth", b"{}", 0),
                         ("adaptnav/v1/sensor/gps", b"junk", 0), ("adaptnav/v1/command", b'{"type":"reset"}', 0),
                         ("adaptnav/v 1/sensor/gps", _seq_sample(11, 4), 0)], samples)
    assert samples == [ParsedSample("v1", "gps", SensorSample(10.0, "position", (1.5,), seq=3)), None, None, None, None]


def test_a_vehicle_touched_after_a_restore_is_released_when_idle():
    ingest = Ingest(idle_release_s=10.0)
    ingest.receive("adaptnav/v1/sensor/gps", SAMPLE % 1, 0)
    restored = Ingest(idle_release_s=10.0, prefix="adaptnav", engine=ingest.engine())
    restored.touch("adaptnav", "v1", 5 * 10**9)
    assert restored.release_idle(20 * 10**9) == [("adaptnav", "v1")] and restored.engine().vehicles == {}
