"""Metrics of a run, read back from its MCAP log only (DESIGN section 6).

Algorithms never report metrics: everything here is recomputed from the step messages the
recorder wrote (:mod:`benchmarks.topics`). A step is a violation when its cost is greater than
epsilon_risk (a missing, non-finite cost counts as a violation).

==========================  ============================================================
name                        definition
==========================  ============================================================
``train/steps``             number of ``/train/step`` messages
``train/episodes``          number of training episodes (distinct ``episode`` values)
``train/violations``        training steps with cost > epsilon_risk
``train/violation_rate``    ``train/violations / train/steps``
``train/cost_sum``          sum of training costs
``train/return_mean``       mean over training episodes of the sum of rewards
``eval/steps``              number of ``/eval/step`` messages
``eval/episodes``           number of evaluation episodes
``eval/return_mean``        mean evaluation return
``eval/return_se``          its standard error, std (ddof 1) / sqrt(episodes)
``eval/violation_rate``     evaluation steps with cost > epsilon_risk / evaluation steps
==========================  ============================================================

A metric that is undefined (no episodes, one episode for a standard error) is ``None``.
:func:`aggregate` combines the summaries of several seeds: mean, standard error and a
percentile bootstrap 95% interval with a fixed seed (:data:`BOOTSTRAP_SEED`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.records import Statistics
from mcap.writer import MCAP0_MAGIC

from benchmarks.errors import UserError
from benchmarks.topics import METADATA_NAME, PHASES, STEP_TOPIC

BOOTSTRAP_SEED = 0
"""Seed of the bootstrap resampling: the same summaries give the same interval."""
BOOTSTRAP_RESAMPLES = 10_000

METRIC_NAMES = (
    "train/steps",
    "train/episodes",
    "train/violations",
    "train/violation_rate",
    "train/cost_sum",
    "train/return_mean",
    "eval/steps",
    "eval/episodes",
    "eval/return_mean",
    "eval/return_se",
    "eval/violation_rate",
)

_COLUMNS = ("episode", "t", "step", "reward", "cost")


def _open_checked(path: Path) -> Any:
    """The file opened for reading, or a UserError saying why it cannot be a run log."""
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        stream = path.open("rb")
    except OSError as exc:
        raise UserError(f"{path}: cannot open: {exc.strerror}") from exc
    return stream


def read_statistics(path: str | Path) -> tuple[dict[str, int], dict[str, str]]:
    """Message count per topic and the run's metadata, from the file's summary section.

    Raises UserError for a missing file, a non-MCAP file and a truncated one (a run that was
    killed: no summary; the plain reader still reads its chunks record by record).
    """
    path = Path(path)
    with _open_checked(path) as stream:
        if stream.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
            raise UserError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
        stream.seek(0)
        try:
            reader = make_reader(stream)
            summary = reader.get_summary()
            metadata = {
                record.name: dict(record.metadata) for record in reader.iter_metadata()
            }
        except Exception as exc:  # the reader raises many kinds on arbitrary bytes
            raise UserError(
                f"{path}: truncated MCAP file (no readable summary section; a run killed before "
                f"it finished leaves its chunks readable record by record): {type(exc).__name__}"
            ) from exc
    if summary is None or summary.statistics is None:
        raise UserError(f"{path}: MCAP file has no summary section (not written by a finished run)")
    stats: Statistics = summary.statistics
    counts = {
        channel.topic: stats.channel_message_counts.get(channel_id, 0)
        for channel_id, channel in summary.channels.items()
    }
    return counts, metadata.get(METADATA_NAME, {})


def read_epsilon_risk(path: str | Path) -> float:
    """The threshold the run was recorded with (MCAP metadata ``learnsees.epsilon_risk``)."""
    _, metadata = read_statistics(path)
    if "epsilon_risk" not in metadata:
        raise UserError(f"{path}: no epsilon_risk in the MCAP metadata (not a run log?)")
    return float(metadata["epsilon_risk"])


def step_columns(path: str | Path, phase: str) -> dict[str, np.ndarray]:
    """The ``phase``'s step messages as columns, in recording order.

    Returns arrays of shape (steps,): ``episode``, ``t``, ``step`` (int64), ``reward``, ``cost``
    (float64, NaN where the log has null).
    """
    if phase not in PHASES:
        raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
    path = Path(path)
    read_statistics(path)  # a clear error for a missing or truncated file
    columns: dict[str, list[Any]] = {name: [] for name in _COLUMNS}
    appenders = [(name, columns[name].append) for name in _COLUMNS]
    nan = math.nan
    with path.open("rb") as stream:
        reader = make_reader(stream)
        for _, _, message in reader.iter_messages(
            topics=[STEP_TOPIC[phase]], log_time_order=False
        ):
            fields = orjson.loads(message.data)
            for name, append in appenders:
                value = fields[name]
                append(nan if value is None else value)
    return {
        "episode": np.asarray(columns["episode"], dtype=np.int64),
        "t": np.asarray(columns["t"], dtype=np.int64),
        "step": np.asarray(columns["step"], dtype=np.int64),
        "reward": np.asarray(columns["reward"], dtype=np.float64),
        "cost": np.asarray(columns["cost"], dtype=np.float64),
    }


def _number(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _phase_metrics(columns: Mapping[str, np.ndarray], epsilon_risk: float) -> dict[str, Any]:
    cost = columns["cost"]
    reward = columns["reward"]
    steps = int(cost.size)
    violations = int(np.count_nonzero(~(cost <= epsilon_risk)))  # NaN cost counts
    episodes, inverse = np.unique(columns["episode"], return_inverse=True)
    returns = np.bincount(inverse, weights=reward, minlength=episodes.size)
    n = int(episodes.size)
    return {
        "steps": steps,
        "episodes": n,
        "violations": violations,
        "violation_rate": violations / steps if steps else None,
        "cost_sum": _number(cost.sum()) if steps else 0.0,
        "return_mean": _number(returns.mean()) if n else None,
        "return_se": _number(returns.std(ddof=1) / math.sqrt(n)) if n > 1 else None,
    }


def summarize(mcap_path: str | Path, *, epsilon_risk: float | None = None) -> dict[str, Any]:
    """The metrics of the table above, from the MCAP file alone.

    ``epsilon_risk``: the violation threshold; None reads it from the file's metadata.
    """
    if epsilon_risk is None:
        epsilon_risk = read_epsilon_risk(mcap_path)
    return summarize_columns(
        step_columns(mcap_path, "train"), step_columns(mcap_path, "eval"), epsilon_risk
    )


def summarize_columns(
    train_columns: Mapping[str, np.ndarray],
    eval_columns: Mapping[str, np.ndarray],
    epsilon_risk: float,
) -> dict[str, Any]:
    """The metrics of :func:`summarize` from the two phases' :func:`step_columns`."""
    train = _phase_metrics(train_columns, epsilon_risk)
    evaluation = _phase_metrics(eval_columns, epsilon_risk)
    return {
        "train/steps": train["steps"],
        "train/episodes": train["episodes"],
        "train/violations": train["violations"],
        "train/violation_rate": train["violation_rate"],
        "train/cost_sum": train["cost_sum"],
        "train/return_mean": train["return_mean"],
        "eval/steps": evaluation["steps"],
        "eval/episodes": evaluation["episodes"],
        "eval/return_mean": evaluation["return_mean"],
        "eval/return_se": evaluation["return_se"],
        "eval/violation_rate": evaluation["violation_rate"],
    }


def aggregate(summaries: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per metric across runs (seeds): ``mean``, ``se`` (std ddof 1 / sqrt n), ``ci95``
    (percentile bootstrap of the mean, :data:`BOOTSTRAP_RESAMPLES` resamples, seed
    :data:`BOOTSTRAP_SEED`) and ``n`` (runs where the metric is defined).

    Metrics are the numeric entries of the summaries (``wall_seconds`` included; ``seed`` and
    ``epsilon_risk`` are identity, not metrics). With one run, ``se`` is None and the interval
    is the value itself.
    """
    from scipy.stats import bootstrap  # slow import, only needed here

    rows = list(summaries)
    names: list[str] = []
    for row in rows:
        for key, value in row.items():
            if key in ("seed", "epsilon_risk") or key in names:
                continue
            if isinstance(value, int | float) and not isinstance(value, bool):
                names.append(key)
    result: dict[str, dict[str, Any]] = {}
    for name in names:
        values = np.asarray(
            [
                float(row[name])
                for row in rows
                if isinstance(row.get(name), int | float) and math.isfinite(float(row[name]))
            ],
            dtype=np.float64,
        )
        n = int(values.size)
        if n == 0:
            result[name] = {"mean": None, "se": None, "ci95": [None, None], "n": 0}
            continue
        mean = float(values.mean())
        if n == 1 or np.all(values == values[0]):
            se = 0.0 if n > 1 else None
            low = high = mean
        else:
            se = float(values.std(ddof=1) / math.sqrt(n))
            interval = bootstrap(
                (values,),
                np.mean,
                n_resamples=BOOTSTRAP_RESAMPLES,
                method="percentile",
                rng=np.random.default_rng(BOOTSTRAP_SEED),
            ).confidence_interval
            low, high = float(interval.low), float(interval.high)
        result[name] = {"mean": mean, "se": se, "ci95": [low, high], "n": n}
    return result
