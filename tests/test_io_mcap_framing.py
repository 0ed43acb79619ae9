"""MCAP framing: the lean writer against the mcap library's Writer, and chunk decoding against its reader."""

import io
import random
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from adaptnav.io.mcap.framing import ChunkedWriter, RecordedMessage, chunk_messages, chunk_records

LIBRARY_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
RERUN = Path(sys.executable).with_name("rerun")


def _script(seed, n_messages=3000):
    """A random sequence of writer calls: schemas, channels (some registered late), messages, metadata."""
    rng = random.Random(seed)
    calls = [("schema", "Sample", "jsonschema", b'{"type":"object"}'), ("schema", "Other", "jsonschema", b"{}")]
    channels = 0

    def channel():
        nonlocal channels
        channels += 1
        calls.append(("channel", f"adaptnav/v{channels}/sensor/s", "json", rng.choice([0, 1, 2]),
                      {"k": str(channels)} if channels % 2 else {}))

    for _ in range(3):
        channel()
    for k in range(n_messages):
        if rng.random() < 0.002:
            channel()
        if rng.random() < 0.001:
            calls.append(("metadata", f"m{k}", {"a": "1", "b": str(k)}))
        # log times mostly increasing, with ties and some disorder
        log_time = max(0, k * 1000 + rng.choice([0, 0, 0, -1500, 7, 2_000_000]))
        data = rng.randbytes(rng.choice([0, 1, 40, 90, 300, 2500]))
        calls.append(("message", rng.randint(1, channels), log_time, data, log_time + rng.randint(0, 9)))
    return calls


def _play(writer, calls):
    writer.start(profile="", library="adaptnav test")
    for call in calls:
        kind, *args = call
        if kind == "schema":
            writer.register_schema(name=args[0], encoding=args[1], data=args[2])
        elif kind == "channel":
            writer.register_channel(topic=args[0], message_encoding=args[1], schema_id=args[2], metadata=args[3])
        elif kind == "metadata":
            writer.add_metadata(args[0], args[1])
        else:
            writer.add_message(args[0], log_time=args[1], data=args[2], publish_time=args[3])
    writer.finish()


def _ours(calls, compression="zstd", chunk_size=1024 * 1024, zstd_level=3):
    stream = io.BytesIO()
    _play(ChunkedWriter(stream, compression=compression, chunk_size=chunk_size, zstd_level=zstd_level), calls)
    return stream.getvalue()


def _library(calls, compression="zstd", chunk_size=1024 * 1024):
    stream = io.BytesIO()
    _play(Writer(stream, chunk_size=chunk_size, compression=LIBRARY_COMPRESSION[compression]), calls)
    return stream.getvalue()


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
@pytest.mark.parametrize("chunk_size", [1024 * 1024, 5000])
def test_files_are_byte_identical_to_the_mcap_writer(compression, chunk_size):
    calls = _script(seed=len(compression) + chunk_size)
    ours = _ours(calls, compression, chunk_size)
    assert ours == _library(calls, compression, chunk_size)
    chunks = make_reader(io.BytesIO(ours)).get_summary().chunk_indexes
    assert len(chunks) > 100 if chunk_size == 5000 else len(chunks) == 2


@pytest.mark.parametrize("calls", [
    [],
    [("schema", "S", "jsonschema", b"{}"), ("channel", "a/b/estimate", "json", 1, {})],
    [("channel", "a/b/estimate", "json", 0, {}), ("metadata", "adaptnav", {"axes.b": "x"})],
])
def test_files_without_messages_are_byte_identical_too(calls):
    assert _ours(calls) == _library(calls)


def _written(calls):
    """(topic, log_time, publish_time, data) of the messages in call order."""
    topics = {}
    out = []
    for kind, *args in calls:
        if kind == "channel":
            topics[len(topics) + 1] = args[0]
        elif kind == "message":
            out.append((topics[args[0]], args[1], args[3], args[2]))
    return out


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_the_mcap_reader_reads_everything_back_with_and_without_the_summary(compression):
    calls = _script(seed=7)
    data = _ours(calls, compression, chunk_size=20_000, zstd_level=1)
    written = _written(calls)
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    in_file_order = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in
                     reader.iter_messages(log_time_order=False)]
    assert in_file_order == written
    in_time_order = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in
                     reader.iter_messages(log_time_order=True)]
    assert sorted(in_time_order) == sorted(written)
    assert [m[1] for m in in_time_order] == sorted(m[1] for m in written)
    summary = reader.get_summary()
    stats = summary.statistics
    per_channel = {}
    for topic, *_ in written:
        per_channel[topic] = per_channel.get(topic, 0) + 1
    assert stats.message_count == len(written)
    assert {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()} == per_channel
    assert (stats.message_start_time, stats.message_end_time) == (min(m[1] for m in written),
                                                                  max(m[1] for m in written))
    assert stats.channel_count == len(summary.channels) == sum(c[0] == "channel" for c in calls)
    assert stats.schema_count == len(summary.schemas) == 2
    assert stats.metadata_count == sum(c[0] == "metadata" for c in calls) > 0
    assert stats.chunk_count == len(summary.chunk_indexes) > 10
    assert {c.compression for c in summary.chunk_indexes} == {compression}
    # Without the summary: a stream that cannot seek is read record by record, CRCs checked.
    unseekable = io.BufferedReader(_Unseekable(data))
    sequential = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in
                  make_reader(unseekable, validate_crcs=True).iter_messages(log_time_order=False)]
    assert sequential == written


class _Unseekable(io.RawIOBase):
    def __init__(self, data):
        self._data = io.BytesIO(data)

    def readable(self):
        return True

    def readinto(self, buffer):
        chunk = self._data.read(len(buffer))
        buffer[: len(chunk)] = chunk
        return len(chunk)


def _chunks(data):
    """Each chunk record of a file, read by the mcap library."""
    stream = io.BytesIO(data)
    for index in make_reader(stream).get_summary().chunk_indexes:
        stream.seek(index.chunk_start_offset + 9)
        yield Chunk.read(ReadDataStream(stream))


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_chunk_messages_are_the_library_s_messages_sorted_by_log_time(compression):
    calls = _script(seed=3, n_messages=2000)
    data = _ours(calls, compression, chunk_size=30_000)
    topics = {c.id: c.topic for c in make_reader(io.BytesIO(data)).get_summary().channels.values()}
    total = 0
    for chunk in _chunks(data):
        library = [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
        library.sort(key=lambda m: m.log_time)
        ours = chunk_messages(chunk_records(chunk), topics)
        assert ours == [RecordedMessage(topics[m.channel_id], m.log_time, m.publish_time, m.data) for m in library]
        assert all(type(m) is RecordedMessage and type(m.data) is bytes for m in ours)
        total += len(ours)
    assert total == 2000


def _message_record(channel_id, log_time, data):
    return (bytes([0x05]) + (22 + len(data)).to_bytes(8, "little") + channel_id.to_bytes(2, "little")
            + bytes(4) + log_time.to_bytes(8, "little") + log_time.to_bytes(8, "little") + data)


def test_records_other_than_messages_are_skipped_and_ties_keep_file_order():
    unknown = bytes([0x80]) + (3).to_bytes(8, "little") + b"xyz"
    records = _message_record(1, 5, b"b") + unknown + _message_record(2, 3, b"a") + _message_record(1, 3, b"c")
    assert chunk_messages(records, {1: "x", 2: "y"}) == [
        RecordedMessage("y", 3, 3, b"a"), RecordedMessage("x", 3, 3, b"c"), RecordedMessage("x", 5, 5, b"b")]


@pytest.mark.parametrize(("records", "error"), [
    (_message_record(1, 5, b"abc")[:-1], ValueError),  # the record runs past the chunk
    (_message_record(1, 5, b"abc") + b"\x05\x00", struct.error),  # a record head cut short
    (bytes([0x05]) + (21).to_bytes(8, "little") + bytes(21), ValueError),  # too short for a message
    (_message_record(9, 5, b"abc"), KeyError),  # a channel that was never registered
])
def test_damaged_chunk_records_raise(records, error):
    with pytest.raises(error):
        chunk_messages(records, {1: "x"})


def test_chunk_records_check_the_crc_and_the_decompression():
    records = _message_record(1, 5, b"abc")
    good = Chunk(compression="", data=records, message_start_time=5, message_end_time=5,
                 uncompressed_crc=zlib.crc32(records), uncompressed_size=len(records))
    assert chunk_records(good) == records
    unchecked = Chunk(compression="", data=records, message_start_time=5, message_end_time=5,
                      uncompressed_crc=0, uncompressed_size=len(records))
    assert chunk_records(unchecked) == records
    for bad in (Chunk(compression="", data=records, message_start_time=5, message_end_time=5,
                      uncompressed_crc=zlib.crc32(records) ^ 1, uncompressed_size=len(records)),
                Chunk(compression="brotli", data=records, message_start_time=5, message_end_time=5,
                      uncompressed_crc=0, uncompressed_size=len(records)),
                Chunk(compression="zstd", data=b"\x28\xb5\x2f\xfd" + bytes(20), message_start_time=5,
                      message_end_time=5, uncompressed_crc=0, uncompressed_size=len(records)),
                Chunk(compression="lz4", data=records, message_start_time=5, message_end_time=5,
                      uncompressed_crc=0, uncompressed_size=len(records))):
        with pytest.raises(ValueError):
            chunk_records(bad)


def test_a_refused_message_leaves_the_file_whole():
    stream = io.BytesIO()
    w = ChunkedWriter(stream)
    w.start()
    channel = w.register_channel("a/b/estimate", "json", 0)
    w.add_message(channel, 1, b"one", 1)
    for log_time, channel_id in ((-1, channel), (2**64, channel), (2, 70_000)):
        with pytest.raises(struct.error):
            w.add_message(channel_id, log_time, b"bad", 2)
    w.add_message(channel, 3, b"three", 3)
    w.finish()
    reader = make_reader(io.BytesIO(stream.getvalue()), validate_crcs=True)
    assert [m.data for _, _, m in reader.iter_messages()] == [b"one", b"three"]
    assert reader.get_summary().statistics.message_count == 2


def test_an_unknown_compression_is_refused():
    with pytest.raises(ValueError, match="compression"):
        ChunkedWriter(io.BytesIO(), compression="gzip")


@pytest.mark.skipif(shutil.which(str(RERUN)) is None, reason="the rerun command line is not installed")
def test_an_independent_mcap_implementation_finds_no_issue(tmp_path):
    path = tmp_path / "many_chunks.mcap"
    calls = [c for c in _script(seed=11) if c[0] != "message" or c[1] <= 3]
    path.write_bytes(_ours(calls, "zstd", chunk_size=20_000, zstd_level=1))
    result = subprocess.run([str(RERUN), "mcap", "check", str(path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "adaptnav/v1/sensor/s" in result.stdout
