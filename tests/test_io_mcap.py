"""MCAP recordings: channels, schemas, metadata, log-time order, damaged files, time conversion."""

import itertools
import json
import random

import pytest
from contract import write_raw
from mcap.reader import make_reader
from mcap.writer import Writer

from adaptnav.io.mcap.recording import (
    METADATA_NAME,
    RecordedMessage,
    RecordingError,
    RecordingWriter,
    read_recording,
    recording_axes,
    recording_message_count,
    seconds_to_ns,
)
from adaptnav.types import Command, Estimate, SensorSample
from adaptnav.wire.encode import encode_command, encode_estimate, encode_sample
from adaptnav.wire.schema import json_schema

GNSS, DVL, CMD, EST = ("adaptnav/v1/sensor/gnss", "adaptnav/v1/sensor/dvl", "adaptnav/v1/command",
                       "adaptnav/v1/estimate")


def _sample(t, x=1.0):
    return encode_sample(SensorSample(t, "position", (x, -x)))


@pytest.fixture
def recording(tmp_path):
    """Four messages written out of log-time order, with a tie, plus axes metadata."""
    path = tmp_path / "in.mcap"
    est = encode_estimate(Estimate("v1", 0.5, 1, (1.0,), (0.0,), (1.0,), (1.0,), ("gnss",), "normal"))
    with RecordingWriter(path, axes={"v1": ["along", "cross"]}) as w:
        w.write(GNSS, _sample(2.0), 2_000_000_000, 1_999_000_000)
        w.write(DVL, _sample(1.0), 1_000_000_000, 1_000_000_000)
        w.write(CMD, encode_command(Command("reset")), 2_000_000_000, 5)
        w.write(EST, est, 500_000_000, 500_000_000)
        w.set_axes("v2", ["x"])
    return path


def test_messages_come_back_in_log_time_order_with_ties_in_file_order(recording):
    got = list(read_recording(recording))
    assert [(m.topic, m.log_time_ns, m.publish_time_ns) for m in got] == [
        (EST, 500_000_000, 500_000_000),
        (DVL, 1_000_000_000, 1_000_000_000),
        (GNSS, 2_000_000_000, 1_999_000_000),
        (CMD, 2_000_000_000, 5),
    ]
    assert got[2].data == _sample(2.0) and isinstance(got[0], RecordedMessage)


def test_channels_carry_json_with_the_message_json_schema(recording):
    with open(recording, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == {GNSS, DVL, CMD, EST}
    assert header.library.startswith("adaptnav ")
    for key, kind in ((GNSS, "sensor"), (DVL, "sensor"), (CMD, "command"), (EST, "estimate")):
        schema = summary.schemas[channels[key].schema_id]
        assert channels[key].message_encoding == "json"
        assert (schema.encoding, schema.name, schema.data) == ("jsonschema", *json_schema(kind))
    assert channels[GNSS].schema_id == channels[DVL].schema_id  # one schema per message type
    assert len(summary.schemas) == 3
    assert summary.statistics.message_count == 4 and summary.chunk_indexes[0].compression == "zstd"


def test_axes_are_stored_as_adaptnav_metadata(recording):
    with open(recording, "rb") as f:
        (record,) = make_reader(f).iter_metadata()
    assert record.name == METADATA_NAME
    assert record.metadata == {"axes.v1": "along,cross", "axes.v2": "x"}
    assert recording_axes(recording) == {"v1": ["along", "cross"], "v2": ["x"]}
    assert recording_message_count(recording) == 4


def test_axes_entries_that_break_the_name_rules_are_left_out(tmp_path):
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata(METADATA_NAME, {"axes.v1": "x,y", "axes.bad name": "x", "axes.v2": "",
                                       "axes.v3": "a,,b", "vehicles": "v1"})
        w.add_metadata("other", {"axes.v4": "x"})
        w.finish()
    assert recording_axes(path) == {"v1": ["x", "y"]}


def test_bad_axes_are_refused_before_the_file_is_created(tmp_path):
    with pytest.raises(ValueError):
        RecordingWriter(tmp_path / "never.mcap", axes={"v 1": ["x"]})
    assert not (tmp_path / "never.mcap").exists()


def test_a_recording_without_metadata_has_no_axes(tmp_path):
    path = tmp_path / "plain.mcap"
    with RecordingWriter(path) as w:
        w.write(GNSS, _sample(1.0), 1, 1)
    assert recording_axes(path) == {}


def test_the_writer_refuses_what_wire_v1_cannot_record(tmp_path):
    with RecordingWriter(tmp_path / "x.mcap") as w:
        for key in ("adaptnav/v1/alive/gnss", "adaptnav/v1/state", "adaptnav/v 1/estimate", "other/topic"):
            with pytest.raises(ValueError):
                w.write(key, b"{}", 1, 1)
        with pytest.raises(ValueError, match="negative"):
            w.write(GNSS, _sample(1.0), -1, 0)
        with pytest.raises(ValueError):
            w.set_axes("v1", ["a,b"])
        with pytest.raises(ValueError):
            w.set_axes("v1", [])
    assert list(read_recording(tmp_path / "x.mcap")) == []


def _mcap_order(path):
    with open(path, "rb") as f:
        return [RecordedMessage(c.topic, m.log_time, m.publish_time, m.data)
                for _, c, m in make_reader(f).iter_messages(log_time_order=True)]


@pytest.mark.parametrize("shuffled", [False, True])
def test_order_matches_mcap_log_time_order_across_many_chunks(tmp_path, shuffled):
    """In order, chunks are read one by one; shuffled, they overlap and are merged."""
    messages = [(GNSS if k % 3 else DVL, (k // 2) * 1000, f'{{"k":{k}}}'.encode()) for k in range(3000)]
    if shuffled:
        random.Random(1).shuffle(messages)
    path = tmp_path / "chunked.mcap"
    write_raw(path, messages, chunk_size=2048)
    with open(path, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) > 10
    got = list(read_recording(path))
    assert got == _mcap_order(path)
    assert [m.log_time_ns for m in got] == sorted(m[1] for m in messages)


def test_disorder_inside_chunks_that_do_not_overlap_is_sorted(tmp_path):
    """Each group of ten messages, written newest first, fills exactly one chunk (its last one is big)."""
    messages = []
    for group in range(20):
        for i in range(10):
            payload = b'{"pad":"' + b"x" * (5000 if i == 9 else 10) + b'"}'
            messages.append((GNSS, group * 1_000_000 + (9 - i) * 1000, payload))
    path = tmp_path / "grouped.mcap"
    write_raw(path, messages, chunk_size=4000)
    with open(path, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.message_start_time)
    assert len(chunks) == 20
    assert all(a.message_end_time < b.message_start_time for a, b in itertools.pairwise(chunks))
    got = list(read_recording(path))
    assert [m.log_time_ns for m in got] == sorted(m[1] for m in messages)
    assert got == _mcap_order(path)


def test_a_truncated_recording_yields_what_it_holds_then_fails(tmp_path):
    path = tmp_path / "full.mcap"
    messages = [(GNSS, k * 1000, _sample(k * 1e-6, random.Random(k).random())) for k in range(4000)]
    write_raw(path, messages, chunk_size=4096)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    got = []
    with pytest.raises(RecordingError, match="truncated or damaged after") as info:
        got.extend(read_recording(cut))
    assert 1000 < len(got) < 4000
    assert got == _mcap_order(path)[: len(got)]
    assert "\n" not in str(info.value) and str(cut) in str(info.value)


@pytest.mark.parametrize(("content", "reason"), [
    (None, "cannot open"),
    (b"", "not an MCAP file"),
    (b"t,kind,value\n1,position,3\n", "not an MCAP file"),
    (b"\x89MCAP0\r\n", "truncated or damaged after 0 readable messages"),
    (b"\x89MCAP0\r\n" + bytes(range(256)) * 4, "truncated or damaged after 0 readable messages"),
])
def test_unreadable_files_raise_a_one_line_recording_error(tmp_path, content, reason):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(RecordingError) as info:
        list(read_recording(path))
    message = str(info.value)
    assert reason in message and str(path) in message and "\n" not in message


def test_a_directory_is_not_a_recording(tmp_path):
    with pytest.raises(RecordingError, match="cannot open"):
        read_recording(tmp_path)


@pytest.mark.parametrize("where", ["middle", "zstd frame header"])
def test_a_damaged_chunk_is_reported(tmp_path, where):
    path = tmp_path / "rec.mcap"
    with RecordingWriter(path) as w:
        for k in range(200):
            w.write(GNSS, _sample(float(k), float(k)), k, k)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    # opcode, length, three times, CRC, "zstd" with its length, records length
    records = chunk.chunk_start_offset + 9 + 3 * 8 + 4 + 4 + 4 + 8
    assert data[records:records + 4] == b"\x28\xb5\x2f\xfd"  # the zstd frame magic
    start = chunk.chunk_start_offset + chunk.chunk_length // 2 if where == "middle" else records
    data[start:start + 8] = bytes(8)
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError) as info:
        list(read_recording(path))
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(("t", "ns"), [
    (0.0, 0),
    (1.0, 1_000_000_000),
    (0.1, 100_000_000),
    (1e-9, 1),
    (0.4e-9, 0),
    (0.6e-9, 1),
    (12.345678901, 12_345_678_901),
    (1_765_000_000.123456, 1_765_000_000_123_456_001),  # nearest ns of the float closest to the literal
    (-1.5, -1_500_000_000),
])
def test_seconds_to_ns_rounds_to_the_nearest_nanosecond(t, ns):
    assert seconds_to_ns(t) == ns


def test_seconds_to_ns_is_exact_for_sim_steps():
    assert all(seconds_to_ns(k * 0.01) == k * 10_000_000 for k in range(100_000))


@pytest.mark.parametrize("t", [float("nan"), float("inf"), -float("inf")])
def test_seconds_to_ns_refuses_non_finite_times(t):
    with pytest.raises(ValueError):
        seconds_to_ns(t)


def test_written_payloads_are_byte_identical_when_read_back(tmp_path):
    path = tmp_path / "rt.mcap"
    payloads = [_sample(k * 0.25, k * 1.5) for k in range(50)]
    with RecordingWriter(path) as w:
        for k, p in enumerate(payloads):
            w.write(GNSS, p, seconds_to_ns(k * 0.25), seconds_to_ns(k * 0.25))
    got = list(read_recording(path))
    assert [m.data for m in got] == payloads
    assert [json.loads(m.data)["t"] for m in got] == [m.log_time_ns / 1e9 for m in got]
