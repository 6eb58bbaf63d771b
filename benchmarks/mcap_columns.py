"""A run's ``steps.mcap`` re-laid out for a log pack, and re-created from it byte for byte.

A step log is small-JSON messages in zstd chunks (:mod:`benchmarks.mcap_stream`). Compressed
once per chunk at level 1, and framed by per-message heads and indexes, it compresses little
further as a whole. :func:`encode` undoes the framing into streams a whole-archive compressor
(xz in :mod:`benchmarks.packs`) does well on; :func:`decode` rebuilds the original file:

- every top-level record except chunks, and the message indexes that follow them, is kept
  as its bytes (header, schemas, channels, metadata, summary, footer);
- a chunk's compressed records become its messages, in four streams over the whole file:
  channel id (u16), log time (delta to the previous message, zigzag varint), the message's
  JSON with each number replaced by a 0 byte (its template; the templates of a topic's
  messages repeat), and each number in a column of its own per (channel, position) (the
  rewards of ``/train/step`` side by side, then its costs, ...);
- in a column, a number whose text is Python's ``repr`` of its float (the recorder's floats,
  shortest round-trip) is stored as its 8 IEEE-754 bytes, one stream per byte (sign and
  exponent, then the mantissa from its top; a float32 action's low mantissa bytes are all 0),
  any other number (integers, other spellings) as its text; one tag byte per number says
  which; a column whose numbers store smaller as text (a few values recurring) is all text;
- the chunk is re-compressed at the level and with the checksum flag the writer uses, and
  its message index records are re-derived from its messages.

Re-creation is deterministic for a given zstd library, and nothing is trusted to it:
:func:`encode` keeps a chunk as its compressed bytes unless re-compressing its records gives
those bytes back, keeps message indexes unless re-deriving them gives them back, and keeps a
chunk's records unless each message fits the framing (sequence 0, publish time = log time,
no raw 0 or newline byte in its data). The caller checks the decoded file's sha256
(:func:`benchmarks.packs.write_pack` at pack time, verification at verify time).
"""

from __future__ import annotations

import json
import lzma
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass

import zstandard
from mcap.opcode import Opcode

MAGIC = b"learnsees-mcap-columns 1\n"
"""First bytes of an encoded log; the version of this layout."""
MCAP_MAGIC = b"\x89MCAP0\r\n"
ZSTD_LEVEL = 1
"""The chunk compression level of :class:`benchmarks.mcap_stream.ChunkedMcapWriter`."""

_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_INDEX_HEAD = struct.Struct("<BQHI")
_NUMBER = re.compile(rb"(-?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?)")
_LITERAL, _CHUNK = b"L", b"C"
_DERIVED_INDEXES = 1
_FLOAT, _TEXT = 0, 1
"""Tags of a column's numbers: stored as the 8 bytes of a double, or as text."""
COLUMN_STREAMS = ("tags", *(f"byte {i}" for i in range(8)), "text")
"""The streams of one column, in order."""


class ColumnsError(ValueError):
    """An encoded log that cannot be decoded (truncated, or not this layout)."""


@dataclass(frozen=True)
class _Message:
    channel: int
    log_time: int
    data: bytes


def is_mcap(head: bytes) -> bool:
    """Whether ``head`` (a file's first bytes) starts an MCAP file."""
    return head.startswith(MCAP_MAGIC)


# -- varints ----------------------------------------------------------------------------------


def _varint(value: int, out: bytearray) -> None:
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)


def _read_varints(data: bytes) -> Iterator[int]:
    value = shift = 0
    for byte in data:
        value |= (byte & 0x7F) << shift
        if byte & 0x80:
            shift += 7
        else:
            yield value
            value = shift = 0


def _zigzag(value: int) -> int:
    return value * 2 if value >= 0 else -value * 2 - 1


def _unzigzag(value: int) -> int:
    return value // 2 if value % 2 == 0 else -(value + 1) // 2


# -- records ----------------------------------------------------------------------------------


def _records(raw: bytes) -> Iterator[tuple[int, int, int]]:
    """``(opcode, start, end)`` of each top-level record after the leading magic."""
    position = len(MCAP_MAGIC)
    end_of_records = len(raw) - len(MCAP_MAGIC)
    while position < end_of_records:
        opcode, length = _RECORD_HEAD.unpack_from(raw, position)
        end = position + _RECORD_HEAD.size + length
        if end > end_of_records:
            raise ColumnsError("a record runs past the end of the file")
        yield opcode, position, end
        position = end
    if position != end_of_records:
        raise ColumnsError("records do not end at the closing magic")


def _chunk_parts(raw: bytes, start: int) -> tuple[int, str, int]:
    """Offset of a chunk record's compressed records, its compression, and their length."""
    cursor = start + _RECORD_HEAD.size + 8 * 3 + 4  # start/end time, uncompressed size, crc
    (name_length,) = struct.unpack_from("<I", raw, cursor)
    compression = raw[cursor + 4 : cursor + 4 + name_length].decode()
    cursor += 4 + name_length
    (records_length,) = struct.unpack_from("<Q", raw, cursor)
    return cursor + 8, compression, records_length


def _messages(records: bytes) -> list[_Message] | None:
    """A chunk's messages, or None unless each one is a Message record in the writer's
    framing (sequence 0, publish time = log time) with data free of 0 and newline bytes."""
    messages = []
    position = 0
    while position < len(records):
        if len(records) - position < _MESSAGE_HEAD.size:
            return None
        opcode, length, channel, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(
            records, position
        )
        end = position + _RECORD_HEAD.size + length
        if (opcode != Opcode.MESSAGE or sequence != 0 or publish_time != log_time
                or length < _MESSAGE_HEAD.size - _RECORD_HEAD.size or end > len(records)):
            return None
        data = records[position + _MESSAGE_HEAD.size : end]
        if b"\x00" in data or b"\n" in data:
            return None
        messages.append(_Message(channel, log_time, data))
        position = end
    return messages


def _chunk_records(messages: list[_Message]) -> tuple[bytes, bytes]:
    """A chunk's uncompressed records and the message index records the writer puts after
    it (channels in id order, as registered)."""
    out = bytearray()
    index: dict[int, list[int]] = {}
    for message in messages:
        index.setdefault(message.channel, []).extend((message.log_time, len(out)))
        out += _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, _MESSAGE_HEAD.size - _RECORD_HEAD.size + len(message.data),
            message.channel, 0, message.log_time, message.log_time,
        )
        out += message.data
    indexes = bytearray()
    for channel in sorted(index):
        body = struct.pack(f"<{len(index[channel])}Q", *index[channel])
        indexes += _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel, len(body))
        indexes += body
    return bytes(out), bytes(indexes)


def _compressor() -> zstandard.ZstdCompressor:
    return zstandard.ZstdCompressor(level=ZSTD_LEVEL, write_checksum=True)


# -- encode -----------------------------------------------------------------------------------


class _Streams:
    """The streams an encoding is made of, filled message by message."""

    def __init__(self) -> None:
        self.skeleton = bytearray()
        self.channels = bytearray()
        self.times = bytearray()
        self.templates = bytearray()
        self.columns: dict[tuple[int, int], list[bytes]] = {}
        self._last_time = 0

    def literal(self, data: bytes) -> None:
        if data:
            self.skeleton += _LITERAL + struct.pack("<Q", len(data)) + data

    def chunk(self, messages: list[_Message], flags: int) -> None:
        self.skeleton += _CHUNK + struct.pack("<IB", len(messages), flags)
        for message in messages:
            self.channels += struct.pack("<H", message.channel)
            _varint(_zigzag(message.log_time - self._last_time), self.times)
            self._last_time = message.log_time
            parts = _NUMBER.split(message.data)
            self.templates += b"\x00".join(parts[0::2]) + b"\n"
            for position, number in enumerate(parts[1::2]):
                self.columns.setdefault((message.channel, position), []).append(number)

    def joined(self) -> bytes:
        keys = sorted(self.columns)
        parts = [bytes(self.skeleton), bytes(self.channels), bytes(self.times),
                 bytes(self.templates)]
        for key in keys:
            parts += _column_streams(self.columns[key])
        header = {"columns": [list(key) for key in keys], "lengths": [len(p) for p in parts]}
        return MAGIC + json.dumps(header).encode() + b"\n" + b"".join(parts)


def _column_streams(numbers: list[bytes]) -> list[bytes]:
    """The :data:`COLUMN_STREAMS` of one column's number texts: its floats as bytes, or all of
    it as text, whichever xz (at its fastest preset, a cheap stand-in for the archive's)
    stores in fewer bytes. Text wins where a few values recur (a policy's clipped actions,
    repeated as whole strings), bytes where every value is new (rewards, a Gaussian's
    actions)."""
    as_bytes = _float_streams(numbers)
    as_text = [bytes([_TEXT]) * len(numbers), *(b"",) * 8, b"".join(t + b"\n" for t in numbers)]
    if _cost(as_text) <= _cost(as_bytes):
        return as_text
    return as_bytes


def _cost(parts: list[bytes]) -> int:
    return sum(len(lzma.compress(part, preset=0)) for part in parts if part)


def _float_streams(numbers: list[bytes]) -> list[bytes]:
    tags = bytearray()
    floats: list[float] = []
    texts = bytearray()
    for text in numbers:
        value = float(text)
        if repr(value).encode() == text:
            tags.append(_FLOAT)
            floats.append(value)
        else:
            tags.append(_TEXT)
            texts += text + b"\n"
    packed = struct.pack(f">{len(floats)}d", *floats)
    return [bytes(tags), *(packed[i::8] for i in range(8)), bytes(texts)]


def _column_numbers(parts: list[bytes]) -> list[bytes]:
    """The number texts of one column from its :data:`COLUMN_STREAMS`."""
    tags, planes, texts = parts[0], parts[1:9], parts[9]
    count = tags.count(_FLOAT)
    if any(len(plane) != count for plane in planes):
        raise ColumnsError("a column's byte streams differ in length")
    packed = bytearray(8 * count)
    for i, plane in enumerate(planes):
        packed[i::8] = plane
    floats = iter(struct.unpack(f">{count}d", packed))
    words = iter(texts.split(b"\n"))
    try:
        return [repr(next(floats)).encode() if tag == _FLOAT else next(words) for tag in tags]
    except StopIteration:
        raise ColumnsError("a column's text stream ends early") from None


def encode(raw: bytes) -> bytes:
    """The streams of the MCAP file ``raw`` (see the module docstring); :func:`decode` gives
    ``raw`` back. A file that is not an MCAP raises :class:`ColumnsError`."""
    if not (is_mcap(raw) and raw.endswith(MCAP_MAGIC)):
        raise ColumnsError("not an MCAP file")
    streams = _Streams()
    kept_from = 0  # the bytes from here to the next re-created chunk are kept as they are
    skip_to = 0  # message indexes re-derived: not kept
    for opcode, start, end in _records(raw):
        if start < skip_to or opcode != Opcode.CHUNK:
            continue
        offset, compression, length = _chunk_parts(raw, start)
        if compression != "zstd" or offset + length != end:
            continue
        frame = raw[offset:end]
        try:
            records = zstandard.ZstdDecompressor().decompress(frame)
        except zstandard.ZstdError:
            continue
        messages = _messages(records)
        if messages is None:
            continue
        rebuilt, indexes = _chunk_records(messages)
        if rebuilt != records or _compressor().compress(rebuilt) != frame:
            continue
        streams.literal(raw[kept_from:offset])
        derived = raw[end : end + len(indexes)] == indexes
        streams.chunk(messages, _DERIVED_INDEXES if derived else 0)
        kept_from = skip_to = end + len(indexes) if derived else end
    streams.literal(raw[kept_from:])
    return streams.joined()


# -- decode -----------------------------------------------------------------------------------


def _split(encoded: bytes) -> tuple[list[list[int]], list[bytes]]:
    if not encoded.startswith(MAGIC):
        raise ColumnsError("not an encoded log (no mcap-columns header)")
    line_end = encoded.find(b"\n", len(MAGIC))
    try:
        header = json.loads(encoded[len(MAGIC) : line_end])
        columns, lengths = header["columns"], header["lengths"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ColumnsError(f"unreadable header: {exc}") from None
    if line_end < 0 or len(lengths) != 4 + len(COLUMN_STREAMS) * len(columns):
        raise ColumnsError("unreadable header")
    parts, cursor = [], line_end + 1
    for length in lengths:
        parts.append(encoded[cursor : cursor + int(length)])
        cursor += int(length)
    if cursor != len(encoded):
        raise ColumnsError(f"{len(encoded)} bytes where the header says {cursor}")
    return columns, parts


def streams(encoded: bytes) -> list[tuple[str, int | None, bytes]]:
    """The streams of an encoding as ``(name, channel id or None, bytes)``: ``skeleton``,
    ``channels``, ``times``, ``templates`` (of every channel), then the
    :data:`COLUMN_STREAMS` of each ``column <position>`` of one channel (to measure what each
    part of a log costs in a pack)."""
    keys, parts = _split(encoded)
    names: list[tuple[str, int | None]] = [
        ("skeleton", None), ("channels", None), ("times", None), ("templates", None),
        *((f"column {int(p)} {name}", int(c)) for c, p in keys for name in COLUMN_STREAMS),
    ]
    return [(name, channel, part) for (name, channel), part in zip(names, parts, strict=True)]


def decode(encoded: bytes) -> bytes:
    """The MCAP file :func:`encode` made ``encoded`` from; :class:`ColumnsError` for bytes
    that do not decode (the caller checks the result's sha256: a wrong file is caught there)."""
    keys, parts = _split(encoded)
    skeleton, channels, times, templates = parts[:4]
    width = len(COLUMN_STREAMS)
    columns = {(int(c), int(p)): iter(_column_numbers(parts[4 + width * i : 4 + width * (i + 1)]))
               for i, (c, p) in enumerate(keys)}  # fmt: skip
    channel_ids = iter(struct.unpack(f"<{len(channels) // 2}H", channels[: len(channels) // 2 * 2]))
    deltas = _read_varints(times)
    lines = iter(templates.split(b"\n"))
    compressor = _compressor()
    out = bytearray()
    position, log_time = 0, 0
    try:
        while position < len(skeleton):
            kind = skeleton[position : position + 1]
            if kind == _LITERAL:
                (length,) = struct.unpack_from("<Q", skeleton, position + 1)
                start = position + 9
                out += skeleton[start : start + length]
                position = start + length
                continue
            if kind != _CHUNK:
                raise ColumnsError(f"unknown skeleton entry {kind!r}")
            count, flags = struct.unpack_from("<IB", skeleton, position + 1)
            position += 6
            messages = []
            for _ in range(count):
                channel = next(channel_ids)
                log_time += _unzigzag(next(deltas))
                pieces = next(lines).split(b"\x00")
                data = bytearray(pieces[0])
                for index, piece in enumerate(pieces[1:]):
                    data += next(columns[(channel, index)]) + piece
                messages.append(_Message(channel, log_time, bytes(data)))
            records, indexes = _chunk_records(messages)
            out += compressor.compress(records)
            if flags & _DERIVED_INDEXES:
                out += indexes
    except (StopIteration, KeyError, struct.error) as exc:
        raise ColumnsError(f"the streams end early or disagree ({type(exc).__name__})") from None
    return bytes(out)
