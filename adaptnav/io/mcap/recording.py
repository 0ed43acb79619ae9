"""wire-v1 recordings: MCAP files with one JSON channel per key expression.

Writing: :class:`RecordingWriter` creates a channel per topic on first use, with message encoding
``json`` and a ``jsonschema`` schema holding the payload's JSON Schema, compresses with zstd and
stores the axis names of each vehicle in the ``adaptnav`` metadata record as ``axes.<vehicle>``.

Reading: :func:`read_recording` yields every message in ``log_time`` order, ties in file order
(the order of ``mcap``'s own ``log_time_order`` iteration). Chunks that do not overlap in time are
read one at a time, decoded by :mod:`adaptnav.io.mcap.framing` and sorted locally, which is many
times faster than the library's general merge; overlapping chunks fall back to that merge. A
file whose summary section is missing or damaged (a recorder that was killed) is read
sequentially as far as it goes.

The file layout is that of the ``mcap`` library's ``Writer`` with its defaults; the writing is
:class:`~adaptnav.io.mcap.framing.ChunkedWriter`'s.
"""

from __future__ import annotations

import itertools
import math
import os
import struct
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, Message
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from adaptnav import __version__
from adaptnav.io.mcap.framing import ChunkedWriter, RecordedMessage, chunk_messages, chunk_records
from adaptnav.types import is_name
from adaptnav.wire.keys import parse_topic
from adaptnav.wire.schema import json_schema

__all__ = [
    "METADATA_NAME",
    "RecordedMessage",
    "RecordingError",
    "RecordingWriter",
    "read_recording",
    "recording_axes",
    "recording_message_count",
    "seconds_to_ns",
]

METADATA_NAME = "adaptnav"
"""Name of the MCAP metadata record carrying ``axes.<vehicle>``."""

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, OSError)


class RecordingError(Exception):
    """A recording that cannot be read (the message is a one-line reason, naming the file)."""


def seconds_to_ns(t: float) -> int:
    """Seconds to integer nanoseconds, rounded to the nearest; exact to well below 1 ns for epoch times."""
    if not math.isfinite(t):
        raise ValueError(f"time {t!r} is not finite")
    whole = math.floor(t)
    return whole * 1_000_000_000 + round((t - whole) * 1e9)


# ---------------------------------------------------------------- writing


def _joined_axes(vehicle: str, names: Sequence[str]) -> str:
    """The metadata value of a vehicle's axis names; ValueError if they break the wire-v1 rules."""
    if not is_name(vehicle):
        raise ValueError(f"bad vehicle name {vehicle!r}")
    if not names or any("," in n or not n for n in names):
        raise ValueError(f"axis names of {vehicle} must be non-empty and free of commas: {list(names)}")
    return ",".join(names)


class RecordingWriter:
    """Writes a wire-v1 recording; use as a context manager (the file is finished on exit).

    ``write`` accepts the topics that carry a payload (sensor, command, estimate, params, event,
    truth); their schema follows from the topic's kind.

    Crash safety: with ``flush_interval_s`` the file is made complete (a checkpoint: the chunk in
    progress, a summary and a footer, flushed to the operating system) at least that often while
    messages come (checked at each :meth:`write` and :meth:`tick`), so a writer killed with
    SIGKILL leaves a file that every MCAP reader opens, holding everything up to the last
    checkpoint. ``fsync`` also forces each checkpoint to the disk (against power loss). Without
    ``flush_interval_s`` (replay) the bytes depend only on the messages: two runs give equal files.
    The axis names of each vehicle are stored in ``adaptnav`` metadata: in crash-safe mode one
    record per vehicle as soon as they are known, else one record for all at close.
    """

    def __init__(self, path: str | os.PathLike[str], library: str = f"adaptnav {__version__}",
                 axes: Mapping[str, Sequence[str]] | None = None, flush_interval_s: float | None = None,
                 fsync: bool = False) -> None:
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s}")
        for vehicle, names in (axes or {}).items():
            _joined_axes(vehicle, names)  # refused before the file is created
        self._axes: dict[str, str] = {}
        self._unwritten_axes: dict[str, str] = {}
        """Axis names for the one metadata record written at close (without flush_interval_s)."""
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._closed = False
        self._flush_interval_s = flush_interval_s
        self._fsync = fsync
        self._dirty = False
        self._last_checkpoint = time.monotonic()
        self.checkpoints = 0
        self._file: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed in close()
        # zstd level 1: on wire-v1 JSON twice as fast as the default level 3, and smaller
        self._writer = ChunkedWriter(self._file, compression="zstd", zstd_level=1)
        self._writer.start(profile="", library=library)
        for vehicle, names in (axes or {}).items():
            self.set_axes(vehicle, names)
        if flush_interval_s is not None:
            self.checkpoint()  # a valid (empty) file from the start

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_axes(self, vehicle: str, names: Sequence[str]) -> None:
        """Record the axis names of ``vehicle`` (an ``adaptnav`` metadata record, written at once)."""
        joined = _joined_axes(vehicle, names)
        if self._axes.get(vehicle) == joined:
            return
        self._axes[vehicle] = joined
        if self._flush_interval_s is not None:  # crash-safe: at once, one record per vehicle
            self._writer.add_metadata(METADATA_NAME, {f"axes.{vehicle}": joined})
            self._dirty = True
        else:
            self._unwritten_axes[vehicle] = joined

    def _channel(self, topic: str) -> int:
        parts = parse_topic(topic)
        kind = parts.kind if parts is not None else topic.rsplit("/", 1)[-1]
        if kind in ("alive", "state") or (parts is None and kind != "event"):
            # (an event key of a badly named vehicle carries the rejections of its samples)
            raise ValueError(f"{topic!r} is not a wire-v1 topic that carries messages")
        schema_id = self._schemas.get(kind)
        if schema_id is None:
            name, schema = json_schema(kind)
            schema_id = self._schemas[kind] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=schema)
        channel_id = self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id)
        return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Append one message; times are integer nanoseconds (>= 0)."""
        channel_id = self._channels.get(topic)
        if channel_id is None:
            channel_id = self._channel(topic)
        if log_time_ns < 0 or publish_time_ns < 0:
            raise ValueError(f"negative time on {topic}: MCAP times are unsigned nanoseconds")
        self._writer.add_message(channel_id, log_time_ns, data, publish_time_ns)
        self._dirty = True
        if self._flush_interval_s is not None:
            self.tick()

    def tick(self) -> None:
        """Checkpoint if ``flush_interval_s`` has passed since the last one and something was written."""
        if (self._flush_interval_s is not None and self._dirty
                and time.monotonic() - self._last_checkpoint >= self._flush_interval_s):
            self.checkpoint()

    def checkpoint(self) -> None:
        """Make the file complete as it stands (see the class docstring)."""
        self._writer.checkpoint()
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._dirty = False
        self._last_checkpoint = time.monotonic()
        self.checkpoints += 1

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._unwritten_axes:
                axes = {f"axes.{vehicle}": names for vehicle, names in sorted(self._unwritten_axes.items())}
                self._writer.add_metadata(METADATA_NAME, axes)
            self._writer.finish()
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
        finally:
            self._file.close()


# ---------------------------------------------------------------- reading


def _fail(path: str | os.PathLike[str], what: str, error: BaseException | None = None) -> RecordingError:
    detail = f": {error}" if error is not None and str(error) else ""
    return RecordingError(f"{os.fspath(path)}: {what}{detail}".splitlines()[0])


def _open(path: str | os.PathLike[str]) -> IO[bytes]:
    try:
        f = open(path, "rb")  # noqa: SIM115 - handed to the caller
    except OSError as e:
        raise RecordingError(f"{os.fspath(path)}: cannot open: {e.strerror or e}") from e
    if f.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
        f.close()
        raise _fail(path, "not an MCAP file")
    f.seek(0)
    return f


def _summary(f: IO[bytes]) -> Summary | None:
    """The summary section, or None if the file has none or it cannot be read."""
    try:
        return make_reader(f, validate_crcs=True).get_summary()
    except _READ_ERRORS:
        return None


def _non_overlapping(chunks: Sequence[ChunkIndex]) -> bool:
    """Whether chunks (sorted by start time) can be read one by one in log-time, then file, order."""
    return all(
        a.message_end_time < b.message_start_time
        or (a.message_end_time == b.message_start_time and a.chunk_start_offset < b.chunk_start_offset)
        for a, b in itertools.pairwise(chunks)
    )


def _chunkwise(f: IO[bytes], summary: Summary,
               chunks: Iterable[ChunkIndex]) -> Iterator[list[RecordedMessage]]:
    topics = {c.id: c.topic for c in summary.channels.values()}
    for index in chunks:
        f.seek(index.chunk_start_offset + 9)  # skip the opcode byte and the record length
        yield chunk_messages(chunk_records(Chunk.read(ReadDataStream(f))), topics)


def _merged(f: IO[bytes]) -> Iterator[list[RecordedMessage]]:
    for _, channel, m in make_reader(f, validate_crcs=True).iter_messages(log_time_order=True):
        yield [RecordedMessage(channel.topic, m.log_time, m.publish_time, m.data)]


def _sequential(f: IO[bytes], path: str | os.PathLike[str]) -> Iterator[list[RecordedMessage]]:
    """Read in file order as far as the file goes, then sort; raise after yielding if it was cut short."""
    topics: dict[int, str] = {}
    messages: list[RecordedMessage] = []
    error: BaseException | None = None
    f.seek(0)
    try:
        for record in StreamReader(f, validate_crcs=True).records:
            if type(record) is Message:
                messages.append(RecordedMessage(topics[record.channel_id], record.log_time,
                                                record.publish_time, record.data))
            elif type(record) is Channel:
                topics[record.id] = record.topic
    except (*_READ_ERRORS, KeyError) as e:
        error = e
    messages.sort(key=lambda m: m.log_time_ns)
    yield messages
    if error is not None:
        raise _fail(path, f"truncated or damaged after {len(messages)} readable messages", error)


def _batches(f: IO[bytes], path: str | os.PathLike[str]) -> Iterator[list[RecordedMessage]]:
    """The messages in log-time order, in lists (a chunk's worth when chunks do not overlap)."""
    try:
        summary = _summary(f)
        if summary is None or not summary.chunk_indexes:
            yield from _sequential(f, path)
            return
        chunks = sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        try:
            yield from _chunkwise(f, summary, chunks) if _non_overlapping(chunks) else _merged(f)
        except (*_READ_ERRORS, KeyError) as e:
            raise _fail(path, "damaged", e) from e
    finally:
        f.close()


def read_recording(path: str | os.PathLike[str]) -> Iterator[RecordedMessage]:
    """All messages of a recording in ``log_time`` order (ties in file order).

    Raises :class:`RecordingError` at once if the file cannot be opened or is not MCAP, and during
    iteration, after the readable messages, if it turns out truncated or damaged.
    """
    return itertools.chain.from_iterable(_batches(_open(path), path))


def recording_axes(path: str | os.PathLike[str]) -> dict[str, list[str]]:
    """Axis names per vehicle from the ``adaptnav`` metadata record (empty if there is none).

    Entries that break the wire-v1 rules (a bad vehicle name, an empty axis name) are left out.
    """
    with _open(path) as f:
        try:
            records = list(make_reader(f).iter_metadata())
        except _READ_ERRORS:
            return {}
    axes: dict[str, list[str]] = {}
    for record in records:
        if record.name == METADATA_NAME:
            for key, value in record.metadata.items():
                vehicle, names = key.removeprefix("axes."), value.split(",")
                if key.startswith("axes.") and is_name(vehicle) and all(names):
                    axes[vehicle] = names
    return axes


def recording_message_count(path: str | os.PathLike[str]) -> int | None:
    """The number of messages from the summary statistics, or None if the file has none."""
    with _open(path) as f:
        summary = _summary(f)
    return None if summary is None or summary.statistics is None else summary.statistics.message_count
