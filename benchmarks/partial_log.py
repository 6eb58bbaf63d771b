"""What a killed run's log still holds: its records up to the last whole chunk.

A run killed before it finished leaves an MCAP without its summary section and footer
(:mod:`benchmarks.mcap_stream`): the header, schemas, channels and metadata, then whole chunks
(perhaps followed by part of one). :func:`read_partial` reads it record by record and stops at
the first record that is cut off or does not check out, so every message it returns comes from
a whole chunk whose zstd checksum held. ``inspect`` shows this; every other command refuses a
truncated log (:func:`benchmarks.metrics.read_statistics`).

Metrics of a partial log cover its complete episodes only: the steps of the episodes whose
``/<phase>/episode`` message was read (an episode in progress when the run was killed, or cut by
the end of the last chunk, is left out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from benchmarks.errors import UserError
from benchmarks.metrics import summarize_columns
from benchmarks.topics import EPISODE_TOPIC, METADATA_NAME, PHASES, STEP_TOPIC


@dataclass(frozen=True)
class PartialLog:
    """The readable part of a truncated run log."""

    counts: dict[str, int]
    """Messages read per topic (every channel, 0 for one without messages)."""
    metadata: dict[str, str]
    """The run's metadata record."""
    chunks: int
    """Whole chunks read."""
    complete_episodes: dict[str, int]
    """Per phase: episodes whose episode message was read."""
    columns: dict[str, dict[str, np.ndarray]]
    """Per phase: the :func:`~benchmarks.metrics.step_columns` of the complete episodes."""

    def metrics(self, epsilon_risk: float) -> dict[str, Any]:
        """The metrics of :func:`benchmarks.metrics.summarize` over the complete episodes."""
        return summarize_columns(self.columns["train"], self.columns["eval"], epsilon_risk)


def read_partial(path: Path) -> PartialLog:
    """Read ``path`` record by record up to the last whole chunk; UserError when not even its
    header is readable."""
    channels: dict[int, str] = {}
    counts: dict[str, int] = {}
    metadata: dict[str, str] = {}
    steps: dict[str, list[dict[str, Any]]] = {phase: [] for phase in PHASES}
    ended: dict[str, set[int]] = {phase: set() for phase in PHASES}
    step_phase = {topic: phase for phase, topic in STEP_TOPIC.items()}
    episode_phase = {topic: phase for phase, topic in EPISODE_TOPIC.items()}
    chunks = 0
    with path.open("rb") as stream:
        records = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 31).records
        try:
            for record in records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                    counts.setdefault(record.topic, 0)
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    metadata = dict(record.metadata)
                elif isinstance(record, Chunk):
                    messages = [r for r in breakup_chunk(record, validate_crc=True)
                                if isinstance(r, Message)]
                    decoded = [(channels[m.channel_id], orjson.loads(m.data)) for m in messages]
                    chunks += 1
                    for topic, fields in decoded:
                        counts[topic] = counts.get(topic, 0) + 1
                        if topic in step_phase:
                            steps[step_phase[topic]].append(fields)
                        elif topic in episode_phase:
                            ended[episode_phase[topic]].add(int(fields["episode"]))
                elif isinstance(record, DataEnd | Footer):
                    break
        except Exception as exc:  # the cut-off record: what came before it stands
            if not channels and not metadata:
                raise UserError(f"{path}: not a readable MCAP run log ({type(exc).__name__})") \
                    from exc
    columns = {phase: _columns(steps[phase], ended[phase]) for phase in PHASES}
    return PartialLog(
        counts=counts,
        metadata=metadata,
        chunks=chunks,
        complete_episodes={phase: len(ended[phase]) for phase in PHASES},
        columns=columns,
    )


def _columns(messages: list[dict[str, Any]], complete: set[int]) -> dict[str, np.ndarray]:
    kept = [m for m in messages if int(m["episode"]) in complete]

    def column(name: str, dtype: type) -> np.ndarray:
        values = [math.nan if m[name] is None else m[name] for m in kept]
        return np.asarray(values, dtype=dtype)

    return {
        "episode": column("episode", np.int64),
        "t": column("t", np.int64),
        "step": column("step", np.int64),
        "reward": column("reward", np.float64),
        "cost": column("cost", np.float64),
    }
