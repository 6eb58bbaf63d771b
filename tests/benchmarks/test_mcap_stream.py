"""The chunked MCAP writer: what it writes is what the mcap library reads, indexes included."""

from __future__ import annotations

import io
import os

import pytest
import zstandard
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, ChunkIndex, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from benchmarks.mcap_stream import ChunkedMcapWriter


def _write(path, messages, *, chunk_size):
    with ChunkedMcapWriter(path, chunk_size=chunk_size) as writer:
        schema = writer.register_schema("s", "jsonschema", b'{"type":"object"}')
        channels = {
            "/a": writer.register_channel("/a", "json", schema, {}),
            "/b": writer.register_channel("/b", "json", schema, {"k": "v"}),
        }
        writer.add_metadata("meta", {"x": "1"})
        for topic, log_time, data in messages:
            writer.add_message(channels[topic], log_time, data)
    return channels


def _messages(n):
    return [
        ("/a" if i % 3 else "/b", 1_000 + 10 * i, b'{"i":%d,"pad":"%s"}' % (i, b"x" * (i % 50)))
        for i in range(n)
    ]


def test_seeking_reader_gets_every_message_back_with_crcs(tmp_path):
    path = tmp_path / "a.mcap"
    sent = _messages(5000)
    _write(path, sent, chunk_size=20_000)  # many chunks
    with path.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        got = [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in reader.iter_messages(log_time_order=False)
        ]
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    assert got == sent
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    assert stats.message_count == len(sent)
    assert stats.chunk_count == len(summary.chunk_indexes) > 5
    by_topic = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert by_topic == {topic: sum(t == topic for t, _, _ in sent) for topic in ("/a", "/b")}
    assert stats.message_start_time == sent[0][1] and stats.message_end_time == sent[-1][1]
    assert [(m.name, m.metadata) for m in metadata] == [("meta", {"x": "1"})]
    assert summary.channels[2].metadata == {"k": "v"}


def test_records_match_the_library_encoding_and_indexes_point_at_messages(tmp_path):
    """Message and MessageIndex records are packed by hand: check them against mcap's own
    decoders, record by record, and every index entry against the chunk's content."""
    path = tmp_path / "a.mcap"
    sent = _messages(300)
    _write(path, sent, chunk_size=4_000)
    data = path.read_bytes()
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True, emit_chunks=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    indexes = [r for r in records if isinstance(r, MessageIndex)]
    chunk_indexes = [r for r in records if isinstance(r, ChunkIndex)]
    assert len(chunks) == len(chunk_indexes) > 3
    decoded = []
    for chunk, chunk_index in zip(chunks, chunk_indexes, strict=True):
        # the chunk index points at the chunk record
        assert data[chunk_index.chunk_start_offset] == 0x06
        raw = breakup_chunk(chunk, validate_crc=True)
        decoded += [r for r in raw if isinstance(r, Message)]
        for channel_id, offset in chunk_index.message_index_offsets.items():
            index = next(
                r for r in StreamReader(io.BytesIO(data[offset:]), skip_magic=True).records
            )
            assert isinstance(index, MessageIndex) and index.channel_id == channel_id
            assert index in indexes
    assert [(m.log_time, m.data) for m in decoded] == [(t, d) for _, t, d in sent]
    # each MessageIndex entry (log_time, offset in the uncompressed chunk) names a message
    for chunk, chunk_index in zip(chunks, chunk_indexes, strict=True):
        body = breakup_chunk(chunk)
        times = {m.log_time: m for m in body if isinstance(m, Message)}
        for offset in chunk_index.message_index_offsets.values():
            index = next(StreamReader(io.BytesIO(data[offset:]), skip_magic=True).records)
            assert isinstance(index, MessageIndex)
            for log_time, _ in index.records:
                assert times[log_time].channel_id == index.channel_id


def test_a_file_without_summary_is_readable_up_to_its_last_chunk(tmp_path):
    """What SIGKILL leaves: header, schemas, channels, metadata and the chunks written so far."""
    path = tmp_path / "killed.mcap"
    writer = ChunkedMcapWriter(path, chunk_size=2_000)
    schema = writer.register_schema("s", "jsonschema", b"{}")
    channel = writer.register_channel("/a", "json", schema, {})
    sent = [(1_000 + i, b'{"i":%d}' % i) for i in range(1000)]
    for log_time, data in sent:
        writer.add_message(channel, log_time, data)
    on_disk = os.path.getsize(path)
    # no finish(): the file holds only what was handed to the OS (whole chunks)
    with path.open("rb") as stream:
        reader = NonSeekingReader(stream)
        got = []
        with pytest.raises(Exception):  # noqa: B017 - the reader hits the missing footer
            for _, _, message in reader.iter_messages(log_time_order=False):
                got.append((message.log_time, message.data))
    assert 0 < len(got) < len(sent)
    assert got == sent[: len(got)]
    assert os.path.getsize(path) == on_disk
    writer.abandon()


def test_a_corrupted_chunk_is_detected(tmp_path):
    """Chunks carry zstd's content checksum: a flipped byte fails the read instead of
    returning wrong numbers."""
    path = tmp_path / "a.mcap"
    _write(path, _messages(2000), chunk_size=1 << 20)
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    (index,) = summary.chunk_indexes
    chunk = next(
        r for r in StreamReader(io.BytesIO(path.read_bytes()), emit_chunks=True).records
        if isinstance(r, Chunk)
    )
    assert chunk.compression == "zstd" and zstandard.get_frame_parameters(chunk.data).has_checksum
    data = bytearray(path.read_bytes())
    # the compressed bytes end the chunk record; flip one well inside them
    data[index.chunk_start_offset + index.chunk_length - 100] ^= 0x40
    path.write_bytes(bytes(data))
    with path.open("rb") as stream, pytest.raises(Exception, match=r"(?i)corrupt|checksum"):
        list(make_reader(stream).iter_messages())


def _write_syncing(path, messages, *, chunk_size, sync_every, finish=True):
    writer = ChunkedMcapWriter(path, chunk_size=chunk_size)
    schema = writer.register_schema("s", "jsonschema", b'{"type":"object"}')
    channels = {
        "/a": writer.register_channel("/a", "json", schema, {}),
        "/b": writer.register_channel("/b", "json", schema, {"k": "v"}),
    }
    writer.add_metadata("meta", {"x": "1"})
    for i, (topic, log_time, data) in enumerate(messages):
        writer.add_message(channels[topic], log_time, data)
        if sync_every and i % sync_every == sync_every - 1:
            writer.sync()
    if finish:
        writer.finish()
    return writer


@pytest.mark.parametrize("sync_every", [1, 7, 333])
def test_syncing_the_chunk_in_progress_leaves_the_same_bytes(tmp_path, sync_every):
    """A run synced at clock-driven moments writes the file of a run never synced: the
    layout depends on the messages only."""
    sent = _messages(3000)
    _write(tmp_path / "plain.mcap", sent, chunk_size=20_000)
    _write_syncing(tmp_path / "synced.mcap", sent, chunk_size=20_000, sync_every=sync_every)
    assert (tmp_path / "synced.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()


def test_a_killed_file_holds_the_synced_messages(tmp_path):
    """After sync(), the chunk being built is on disk: a SIGKILL now loses nothing of it."""
    path = tmp_path / "killed.mcap"
    sent = _messages(1000)
    writer = _write_syncing(path, sent, chunk_size=20_000, sync_every=0, finish=False)
    writer.sync()
    with path.open("rb") as stream:
        got = []
        with pytest.raises(Exception):  # noqa: B017 - the reader hits the missing footer
            for _, _, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                got.append((message.log_time, message.data))
    assert got == [(t, d) for _, t, d in sent]
    writer.abandon()
