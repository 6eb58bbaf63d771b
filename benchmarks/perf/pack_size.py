"""Bytes per step of a run's ``steps.mcap`` in a log pack, by layout and compressor, and what
one seed of a full budget would take.

    python -m benchmarks.perf.pack_size RUN_DIR_OR_MCAP... [--train-steps 819200]
        [--eval-steps 20000]

Per log: its steps (``/train/step`` and ``/eval/step`` messages), then its bytes per step
(train and eval steps together) three ways, each with xz -9e and zstd -19: the file as it is;
its chunks decompressed in place (the records otherwise as they are); the
:mod:`benchmarks.mcap_columns` layout that :mod:`benchmarks.packs` stores. Last, the full-budget
estimate: the columns layout's streams are compressed one by one and split by phase (a topic's
columns go to its phase, the shared streams by message count), giving xz bytes per training
and per evaluation step; scaled to ``--train-steps`` and ``--eval-steps`` (by default 819,200
and 20 episodes of 1000) and to the solid archive's size, in bytes per training step.
"""

from __future__ import annotations

import argparse
import lzma
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.reader import make_reader

from benchmarks import mcap_columns
from benchmarks.packs import XZ_PRESET

Compressor = Callable[[bytes], int]
COMPRESSORS: dict[str, Compressor] = {
    "xz -9e": lambda data: len(lzma.compress(data, preset=XZ_PRESET)),
    "zstd -19": lambda data: len(zstandard.ZstdCompressor(level=19).compress(data)),
}


@dataclass(frozen=True)
class Phases:
    """Messages per phase and which phase each channel id belongs to."""

    train_steps: int
    eval_steps: int
    train_messages: int
    eval_messages: int
    phase_of: dict[int, str]


def phases(path: Path) -> Phases:
    """Step and message counts per phase, from the MCAP's statistics."""
    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = summary.statistics.channel_message_counts
    phase_of = {cid: ("eval" if ch.topic.startswith("/eval/") else "train")
                for cid, ch in summary.channels.items()}  # fmt: skip
    by_topic = {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
    return Phases(
        train_steps=by_topic.get("/train/step", 0),
        eval_steps=by_topic.get("/eval/step", 0),
        train_messages=sum(n for cid, n in counts.items() if phase_of[cid] == "train"),
        eval_messages=sum(n for cid, n in counts.items() if phase_of[cid] == "eval"),
        phase_of=phase_of,
    )


def chunks_decompressed(raw: bytes) -> bytes:
    """``raw`` with each zstd chunk's records decompressed in place (not a valid MCAP: the
    lengths are the compressed ones; a measure of what the records cost uncompressed)."""
    out = bytearray(raw[:8])
    position = 8
    while position < len(raw) - 8:
        opcode, length = struct.unpack_from("<BQ", raw, position)
        end = position + 9 + length
        if opcode == 0x06:
            cursor = position + 9 + 28
            (name_length,) = struct.unpack_from("<I", raw, cursor)
            cursor += 4 + name_length + 8
            out += raw[position:cursor]
            out += zstandard.ZstdDecompressor().decompress(raw[cursor:end])
        else:
            out += raw[position:end]
        position = end
    return bytes(out + raw[position:])


def measure(path: Path, train_budget: int, eval_budget: int) -> None:
    """Print the sizes of one log (see the module docstring)."""
    raw = path.read_bytes()
    counted = phases(path)
    steps = counted.train_steps + counted.eval_steps
    encoded = mcap_columns.encode(raw)
    assert mcap_columns.decode(encoded) == raw, f"{path}: the columns layout does not re-create it"
    print(f"{path}: {counted.train_steps} train + {counted.eval_steps} eval steps, "
          f"{len(raw):,} bytes = {len(raw) / steps:.2f} B/step as recorded")
    for layout, data in (("file as it is", raw), ("chunks decompressed", chunks_decompressed(raw)),
                         ("columns (the pack's layout)", encoded)):  # fmt: skip
        sizes = ", ".join(f"{name} {size(data) / steps:6.2f}" for name, size in COMPRESSORS.items())
        print(f"  {layout:28s} B/step: {sizes}")
    xz = COMPRESSORS["xz -9e"]
    solid = xz(encoded)
    share = {"train": 0.0, "eval": 0.0}
    messages = counted.train_messages + counted.eval_messages
    for _, channel, part in mcap_columns.streams(encoded):
        size = xz(part) if part else 0
        if channel is None:
            share["train"] += size * counted.train_messages / messages
            share["eval"] += size * counted.eval_messages / messages
        else:
            share[counted.phase_of[channel]] += size
    scale = solid / sum(share.values())
    train_rate = share["train"] * scale / max(counted.train_steps, 1)
    eval_rate = share["eval"] * scale / max(counted.eval_steps, 1)
    full = train_rate * train_budget + eval_rate * eval_budget
    print(f"  columns, xz -9e by phase: {train_rate:.2f} B per train step, {eval_rate:.2f} B per "
          f"eval step; {train_budget:,} train + {eval_budget:,} eval steps: {full / 1e6:.1f} MB "
          f"= {full / train_budget:.2f} B per train step")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("logs", nargs="+", type=Path, help="steps.mcap files or run folders")
    parser.add_argument("--train-steps", type=int, default=819_200)
    parser.add_argument("--eval-steps", type=int, default=20_000)
    args = parser.parse_args()
    for log in args.logs:
        measure(log / "steps.mcap" if log.is_dir() else log, args.train_steps, args.eval_steps)


if __name__ == "__main__":
    main()
