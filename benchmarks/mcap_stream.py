"""A chunked, zstd-compressed MCAP writer for pre-encoded messages, safe against SIGKILL.

Why not ``mcap.writer.Writer.add_message``: it builds a ``Message`` record object and writes
it field by field, about 6 microseconds a message, more than the recorder's whole budget
(200,000 steps per second). This writer keeps the file format in the ``mcap`` library's hands:
the header, schemas, channels, metadata, chunks, chunk indexes, statistics, summary offsets and
footer are the library's record classes written by its ``RecordBuilder``. Only the two records
written once per message, Message and MessageIndex, are packed here with ``struct``/``array``
(byte-identical to the library's encoding; a test checks that).

Integrity: each chunk carries zstd's content checksum, checked whenever it is decompressed
(the MCAP ``uncompressed_crc`` is 0, "not computed"); the summary section has its CRC.

Crash safety: the header, schemas, channels and metadata go to the file at once, outside any
chunk; each chunk and its message indexes go to the OS in one ``os.write`` when the chunk is
full (or :meth:`flush` is called); :meth:`sync` writes the chunk still being built in place,
to be overwritten when it is full. A process killed with SIGKILL therefore leaves a valid MCAP
prefix, readable record by record (``mcap.reader.NonSeekingReader``) up to the last chunk;
only :meth:`finish` writes the summary and footer that seeking readers use.

Resuming (:mod:`benchmarks.checkpoint`): :meth:`state` is the writer's whole position (the
file offset after the last whole chunk, the chunk being built, the indexes and statistics of
the summary to come), :meth:`reopen` continues a file from such a state: it cuts the file back
to that offset and goes on as if it had never stopped, so the finished file has the bytes of
one written in one go.

Same bytes: chunk boundaries depend only on the messages' sizes (never on when they came),
and nothing else in the file depends on the clock or the machine, so the same messages (with
the same log times and the same ``library`` string) give a byte-identical file, synced or not,
for a given ``zstandard`` version.
"""

from __future__ import annotations

import copy
import os
import struct
import sys
import zlib
from array import array
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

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
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC

# Message record: opcode u8, record length u64, then channel_id u16, sequence u32,
# log_time u64, publish_time u64 (22 bytes), then the message data.
_PACK_MESSAGE_HEAD = struct.Struct("<BQHIQQ").pack
_OP_MESSAGE = int(Opcode.MESSAGE)
_MESSAGE_FIXED = 22
# MessageIndex record head: opcode u8, record length u64, channel_id u16, records byte length u32.
_INDEX_HEAD = struct.Struct("<BQHI")
_LITTLE_ENDIAN = sys.byteorder == "little"

DEFAULT_CHUNK_SIZE = 1 << 20
"""Uncompressed bytes per chunk: about 7,000 step messages."""


class ChunkedMcapWriter:
    """Write one MCAP file: ``start`` at construction, :meth:`add_message` per message,
    :meth:`finish` (or leaving the ``with`` block) to write the summary and footer.

    Timestamps are nanoseconds (``log_time``); messages must be added in non-decreasing
    log_time order per chunk for the chunk's time range to be exact (the recorder's clock is
    monotonic).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression_level: int = 1,
        library: str = LIBRARY_IDENTIFIER,
    ) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._position = 0
        self._chunk_size = chunk_size
        # zstd's own content checksum (xxhash64, verified on every decompression) guards each
        # chunk; the MCAP uncompressed_crc is left 0 ("not computed", as the spec allows):
        # zlib.crc32 of a chunk costs as much as compressing it.
        self._compression_level = compression_level
        self._compressor = zstandard.ZstdCompressor(level=compression_level, write_checksum=True)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._message_start = 0
        self._message_end = 0
        self._closed = False
        self._synced_end = 0
        """End of the last :meth:`sync` write (0: none since the last chunk)."""
        # the chunk being built
        self._buffer = bytearray()
        # per channel: log_time, offset in the chunk, log_time, offset, ...
        self._index: dict[int, array[int]] = {}
        self._write_records(MCAP0_MAGIC, Header(profile="", library=library))

    # -- resuming --------------------------------------------------------------------------

    _STATE_FIELDS = (
        "_position", "_chunk_size", "_schemas", "_channels", "_metadata_indexes",
        "_chunk_indexes", "_channel_counts", "_message_count", "_message_start",
        "_message_end", "_buffer", "_index",
    )

    def state(self) -> dict[str, Any]:
        """Everything the rest of the file depends on (picklable): after :meth:`durable`, a
        file cut back to ``state["_position"]`` and :meth:`reopen` give the same bytes."""
        if self._closed:
            raise ValueError("the MCAP file is closed")
        return {name: copy.copy(getattr(self, name)) for name in self._STATE_FIELDS} | {
            "_buffer": bytes(self._buffer),
            "_index": {k: array("Q", v) for k, v in self._index.items()},
            "_compression_level": self._compression_level,
        }

    def durable(self) -> None:
        """The whole chunks written so far are on disk (``fsync``), not only with the OS."""
        os.fsync(self._fd)

    @classmethod
    def reopen(cls, path: str | Path, state: dict[str, Any]) -> ChunkedMcapWriter:
        """Continue the file at ``path`` from :meth:`state`: cut it back to the state's offset
        (a chunk provisionally synced after it, or whole chunks written after it, go) and go
        on writing. ValueError when the file is shorter than that offset."""
        position = int(state["_position"])
        size = os.path.getsize(path)
        if size < position:
            raise ValueError(
                f"{path} holds {size} bytes, fewer than the {position} its checkpoint expects"
            )
        self = cls.__new__(cls)
        self._fd = os.open(path, os.O_WRONLY)
        os.ftruncate(self._fd, position)
        os.lseek(self._fd, position, os.SEEK_SET)
        for name in cls._STATE_FIELDS:
            setattr(self, name, copy.copy(state[name]))
        self._buffer = bytearray(state["_buffer"])
        self._index = {k: array("Q", v) for k, v in state["_index"].items()}
        self._compression_level = int(state["_compression_level"])
        self._compressor = zstandard.ZstdCompressor(
            level=self._compression_level, write_checksum=True
        )
        self._closed = False
        self._synced_end = 0
        return self

    # -- records outside chunks -----------------------------------------------------------

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema; returns its id (1-based)."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write_records(b"", schema)
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        """Add a channel; returns its id (1-based)."""
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._channels.append(channel)
        self._channel_counts[channel.id] = 0
        self._index[channel.id] = array("Q")
        self._write_records(b"", channel)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Add a key-value metadata record (written to the file at once)."""
        offset = self._position
        builder = RecordBuilder()
        Metadata(name=name, metadata=dict(data)).write(builder)
        raw = builder.end()
        self._write(raw)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(raw), name=name))

    # -- messages -------------------------------------------------------------------------

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        """Append one message (``data`` already encoded) to the current chunk."""
        # The hot path of the recorder: keep it to the bare appends.
        buffer = self._buffer
        offset = len(buffer)
        index = self._index[channel_id]
        index.append(log_time)
        index.append(offset)
        buffer += _PACK_MESSAGE_HEAD(
            _OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, 0, log_time, log_time
        )
        buffer += data
        if offset >= self._chunk_size:
            self.flush()

    def flush(self) -> None:
        """Compress the current chunk and hand it and its message indexes to the OS; the next
        message starts a new chunk. The writer calls it when a chunk is full: chunk boundaries
        depend only on the messages, so the same messages give the same bytes."""
        if not self._buffer:
            return
        data, chunk_index, counts = self._chunk()
        for channel_id, n in counts.items():
            self._channel_counts[channel_id] += n
            self._index[channel_id] = array("Q")
        if self._message_count == 0:
            self._message_start = chunk_index.message_start_time
        self._message_start = min(self._message_start, chunk_index.message_start_time)
        self._message_end = max(self._message_end, chunk_index.message_end_time)
        self._message_count += sum(counts.values())
        self._chunk_indexes.append(chunk_index)
        self._buffer = bytearray()
        self._write(data)
        if self._synced_end > self._position:  # a longer provisional copy of the chunk
            os.ftruncate(self._fd, self._position)
        self._synced_end = 0

    def sync(self) -> None:
        """Hand the chunk being built to the OS without ending it: it is written, complete
        with its message indexes, where it will stay, and rewritten in place when it grows.
        A process killed now leaves it readable; the file's layout (and bytes) stay those of
        a run never synced."""
        if not self._buffer:
            return
        data, _, _ = self._chunk()
        view = memoryview(data)
        offset = self._position
        while view:
            written = os.pwrite(self._fd, view, offset)
            view = view[written:]
            offset += written
        self._synced_end = max(self._synced_end, offset)

    def _chunk(self) -> tuple[bytes, ChunkIndex, dict[int, int]]:
        """The current chunk record and its message indexes as bytes (to be written at the
        current position), its chunk index, and the messages per channel in it."""
        times = [entries[0::2] for entries in self._index.values() if entries]
        chunk_start = min(min(t) for t in times)
        chunk_end = max(max(t) for t in times)
        raw = bytes(self._buffer)
        compressed = self._compressor.compress(raw)
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=chunk_start,
            message_end_time=chunk_end,
            uncompressed_crc=0,
            uncompressed_size=len(raw),
        )
        builder = RecordBuilder()
        chunk.write(builder)
        chunk_bytes = builder.end()
        chunk_offset = self._position
        index_offsets: dict[int, int] = {}
        parts = [chunk_bytes]
        cursor = chunk_offset + len(chunk_bytes)
        index_start = cursor
        counts: dict[int, int] = {}
        for channel_id, entries in self._index.items():
            if not entries:
                continue
            ordered = array("Q", entries)
            if not _LITTLE_ENDIAN:
                ordered.byteswap()
            body = ordered.tobytes()
            head = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body))
            index_offsets[channel_id] = cursor
            parts += (head, body)
            cursor += len(head) + len(body)
            counts[channel_id] = len(entries) // 2
        chunk_index = ChunkIndex(
            message_start_time=chunk_start,
            message_end_time=chunk_end,
            chunk_start_offset=chunk_offset,
            chunk_length=len(chunk_bytes),
            message_index_offsets=index_offsets,
            message_index_length=cursor - index_start,
            compression="zstd",
            compressed_size=len(compressed),
            uncompressed_size=len(raw),
        )
        return b"".join(parts), chunk_index, counts

    # -- the end --------------------------------------------------------------------------

    def finish(self) -> None:
        """Flush the last chunk, write DataEnd, the summary section and the footer; close."""
        if self._closed:
            return
        self.flush()
        self._write_records(b"", DataEnd(data_section_crc=0))
        summary_start = self._position
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[McapRecord]) -> None:
            start = builder.count
            for record in records:
                record.write(builder)
            if records:
                offsets.append(
                    SummaryOffset(
                        group_opcode=opcode,
                        group_start=summary_start + start,
                        group_length=builder.count - start,
                    )
                )

        statistics = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._message_start,
            message_end_time=self._message_end,
            channel_message_counts=dict(self._channel_counts),
        )
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            crc,
        )
        footer = RecordBuilder()
        Footer(
            summary_start=summary_start,
            summary_offset_start=summary_offset_start,
            summary_crc=crc,
        ).write(footer)
        self._write(summary + footer.end() + MCAP0_MAGIC)
        if self._synced_end > self._position:
            os.ftruncate(self._fd, self._position)
        os.close(self._fd)
        self._closed = True

    def abandon(self) -> None:
        """Close the file without a summary, as a crash would leave it (after a flush)."""
        if not self._closed:
            self.flush()
            os.close(self._fd)
            self._closed = True

    def __enter__(self) -> ChunkedMcapWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.finish()

    # -- low level ------------------------------------------------------------------------

    def _write_records(self, prefix: bytes, *records: Header | Schema | Channel | DataEnd) -> None:
        builder = RecordBuilder()
        for record in records:
            record.write(builder)
        self._write(prefix + builder.end())

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
