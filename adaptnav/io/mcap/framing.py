"""MCAP record framing on the hot paths: Message records in chunks and their Message Index records.

Layouts from the MCAP format specification (https://mcap.dev/spec, major version 0), integers
little-endian:

- every record: ``opcode uint8 | content length uint64 | content``;
- Message (op 0x05): ``channel_id uint16 | sequence uint32 | log_time uint64 | publish_time uint64 |
  data``, the data being the rest of the record;
- Chunk (op 0x06): ``message_start_time uint64 | message_end_time uint64 | uncompressed_size uint64 |
  uncompressed_crc uint32 | compression (uint32 length, UTF-8) | records (uint64 length, bytes)``;
  the records (Schema, Channel and Message records) are compressed as one block, ``zstd`` or
  ``lz4`` (an LZ4 frame) or ``""`` for none, and the CRC-32 is of the uncompressed block (0: not set);
- Message Index (op 0x07), one per channel after each chunk: ``channel_id uint16 | records
  (uint32 byte length, then log_time uint64 and offset uint64 per message)``, the offset counted
  from the start of the uncompressed records of the chunk.

:func:`chunk_messages` decodes the messages of a chunk with ``struct`` instead of a stream read
per field. :class:`ChunkedWriter` writes a whole file as the ``mcap`` library's ``Writer`` does
with its default options (chunks of 1 MiB, message and chunk indexes, schemas, channels,
statistics, metadata indexes and summary offsets in the summary, CRCs of chunks and summary),
byte for byte, but assembles each chunk in one buffer; every record except the two above is
written by the library's own record classes. :meth:`ChunkedWriter.checkpoint` makes the file
complete as it stands at any time (a recorder killed later leaves a readable file).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping
from operator import itemgetter
from typing import IO, NamedTuple

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
COMPRESSIONS = ("zstd", "lz4", "")
"""Chunk compressions, as named in the Chunk record."""

_RECORD = struct.Struct("<BQ")  # opcode, content length
_MESSAGE = struct.Struct("<BQHIQQ")  # record framing, channel_id, sequence, log_time, publish_time
_MESSAGE_FIELDS = struct.Struct("<HIQQ")
_INDEX_HEAD = struct.Struct("<BQHI")  # record framing, channel_id, byte length of the entries
_MESSAGE_FIELDS_SIZE = _MESSAGE_FIELDS.size  # 22
_by_log_time = itemgetter(1)


class RecordedMessage(NamedTuple):
    """One message of a recording."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


# ---------------------------------------------------------------- reading


def chunk_records(chunk: Chunk) -> bytes:
    """The uncompressed records of a chunk; ValueError if they do not decompress or fail the CRC."""
    try:
        if chunk.compression == "zstd":
            records = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            records = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            records = chunk.data
        else:
            raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    except (zstandard.ZstdError, RuntimeError) as e:  # what the two decompressors raise
        raise ValueError(f"{chunk.compression} chunk does not decompress: {e}") from e
    if chunk.uncompressed_crc != 0 and zlib.crc32(records) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return records


def chunk_messages(records: bytes, topics: Mapping[int, str]) -> list[RecordedMessage]:
    """The Message records among a chunk's ``records``, sorted by log time (ties in file order).

    Other records are skipped. A record running past the end raises ValueError (``struct.error``
    if its opcode and length are cut), a message on a channel missing from ``topics`` KeyError.
    """
    messages = []
    append = messages.append
    record, fields, new = _RECORD.unpack_from, _MESSAGE_FIELDS.unpack_from, tuple.__new__
    position, end = 0, len(records)
    while position < end:
        opcode, length = record(records, position)
        start, position = position + 9, position + 9 + length
        if position > end:
            raise ValueError(f"record at chunk offset {start - 9} runs past the chunk")
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_FIELDS_SIZE:
                raise ValueError(f"message record at chunk offset {start - 9} is too short")
            channel_id, _, log_time, publish_time = fields(records, start)
            append(new(RecordedMessage, (topics[channel_id], log_time, publish_time,
                                         records[start + _MESSAGE_FIELDS_SIZE:position])))
    messages.sort(key=_by_log_time)
    return messages


# ---------------------------------------------------------------- writing


class ChunkedWriter:
    """Writes an MCAP file to ``stream``: the ``mcap`` ``Writer`` API and bytes, a quicker ``add_message``.

    Call :meth:`start`, register schemas and channels, add messages and metadata, then
    :meth:`finish` (which does not close the stream). ``zstd_level`` 3 is the library's.
    """

    def __init__(self, stream: IO[bytes], compression: str = "zstd", chunk_size: int = 1024 * 1024,
                 zstd_level: int = 3) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"unknown chunk compression {compression!r}: one of {COMPRESSIONS}")
        self._stream = stream
        self._compression = compression
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._chunk_size = chunk_size
        self._builder = RecordBuilder()  # records outside chunks, flushed to the stream at once
        self._chunk: list[bytes] = []  # the records of the chunk in progress
        self._chunk_length = 0
        self._index: dict[int, list[int]] = {}  # channel id -> log_time, offset, log_time, offset, ...
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}  # messages per channel, in order of the first one
        self._start_time = self._end_time = 0

    def start(self, profile: str = "", library: str = "") -> None:
        """Write the magic and the Header record."""
        self._stream.write(MAGIC)
        Header(profile, library).write(self._builder)
        self._flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a Schema record (to the chunk in progress); returns its id, from 1."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._add_to_chunk(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        """Add a Channel record (to the chunk in progress); returns its id, from 1."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self._add_to_chunk(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        """Append a Message record (sequence 0) to the chunk in progress; times in ns, unsigned."""
        size = len(data)
        head = _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIELDS_SIZE + size, channel_id, 0, log_time,
                             publish_time)
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        offset = self._chunk_length
        entries += (log_time, offset)
        self._chunk += (head, data)
        self._chunk_length = offset = offset + _MESSAGE.size + size
        if offset > self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record to the data section (before the chunk in progress) and index it."""
        offset = self._stream.tell()
        Metadata(name=name, metadata=dict(data)).write(self._builder)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._builder.count, name=name))
        self._flush()

    def finish(self) -> None:
        """Write the last chunk, the Data End record, the summary, the footer and the magic."""
        self._finish_chunk()
        self._write_tail(chunk_indexes=True)
        self._stream.truncate()  # what is left of a longer checkpoint tail

    def checkpoint(self) -> None:
        """Make the file complete as it stands, and step back so that writing goes on over the tail.

        Finishes the chunk in progress and writes a Data End record, a summary without chunk
        indexes (readers then read the file linearly, as the ``mcap`` reader does without them),
        a footer and the magic. A writer killed afterwards leaves a valid MCAP file holding
        everything up to the checkpoint; one killed while writing the next chunk leaves that
        chunk torn, which sequential readers stop at."""
        self._finish_chunk()
        position = self._stream.tell()
        self._write_tail(chunk_indexes=False)
        self._stream.flush()
        self._stream.seek(position)

    def _write_tail(self, chunk_indexes: bool) -> None:
        DataEnd(data_section_crc=0).write(self._builder)
        self._flush()
        summary_start = self._stream.tell()
        statistics = Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=self._counts,
        )
        groups = [(Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                  (Opcode.STATISTICS, [statistics])]
        if chunk_indexes:
            groups.append((Opcode.CHUNK_INDEX, self._chunk_indexes))
            groups.append((Opcode.ATTACHMENT_INDEX, []))
        groups.append((Opcode.METADATA_INDEX, self._metadata_indexes))
        summary = RecordBuilder()
        offsets = []
        for opcode, records in groups:
            group_start = summary.count
            for r in records:
                r.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=summary.count - group_start))
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start)
        self._stream.write(data)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=zlib.crc32(footer_head, zlib.crc32(data))).write(self._builder)
        self._flush()
        self._stream.write(MAGIC)

    def _flush(self) -> None:
        self._stream.write(self._builder.end())

    def _add_to_chunk(self, record: Schema | Channel) -> None:
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._chunk.append(data)
        self._chunk_length += len(data)
        if self._chunk_length > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        """Write the chunk in progress and its message indexes, if it holds a message."""
        if not self._index:
            return
        records = b"".join(self._chunk)
        times = [t for entries in self._index.values() for t in entries[::2]]
        start, end = min(times), max(times)
        if self._chunk_indexes:
            self._start_time, self._end_time = min(self._start_time, start), max(self._end_time, end)
        else:
            self._start_time, self._end_time = start, end
        if self._compression == "zstd":
            compressed = self._zstd.compress(records)
        elif self._compression == "lz4":
            compressed = lz4.frame.compress(records)
        else:
            compressed = records
        chunk = Chunk(compression=self._compression, data=compressed, message_start_time=start,
                      message_end_time=end, uncompressed_crc=zlib.crc32(records),
                      uncompressed_size=len(records))
        chunk_start = self._stream.tell()
        chunk.write(self._builder)
        chunk_length = self._builder.count
        self._flush()
        index_start = self._stream.tell()
        offsets = {}
        indexes = []
        for channel_id, entries in self._index.items():
            offsets[channel_id] = index_start + sum(map(len, indexes))
            size = 8 * len(entries)
            indexes.append(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + size, channel_id, size)
                           + struct.pack(f"<{len(entries)}Q", *entries))
            self._counts[channel_id] = self._counts.get(channel_id, 0) + len(entries) // 2
        self._stream.write(b"".join(indexes))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=sum(map(len, indexes)), compression=self._compression,
            compressed_size=len(compressed), uncompressed_size=len(records),
        ))
        self._chunk, self._chunk_length, self._index = [], 0, {}
