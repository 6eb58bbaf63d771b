"""Plots of a task's runs, read from their MCAP logs (never from an algorithm's counters).

Two figures per task, one line (or histogram) per algorithm, mean over seeds with a band of
one standard error across seeds:

* learning curves against training steps: episode return, episode cost, and the running
  training violation rate (violations so far / steps so far, so its last value is the run's
  ``train/violation_rate``);
* per-episode training cost histograms, like the right panel of the paper's Figure 4.

The curves use the ``/train/episode`` messages (one per finished episode: ``steps``,
``return``, ``cost_sum``, ``violations``); the training step at which an episode ends is the
running sum of ``steps``.
"""

from __future__ import annotations

import io
import json
import textwrap
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display is needed or wanted

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import EngFormatter
from mcap.reader import make_reader

from benchmarks.atomic import write_bytes_atomic
from benchmarks.errors import UserError
from benchmarks.topics import EPISODE_TOPIC

CURVE_POINTS = 200
"""Points of the common training-step grid that the seeds' curves are interpolated onto."""


@dataclass(frozen=True)
class EpisodeLog:
    """The finished episodes of one phase of one run, in order; arrays of shape (episodes,)."""

    end_step: np.ndarray
    """Phase steps done when the episode ended (running sum of its ``steps``), int."""
    episode_return: np.ndarray
    """Sum of the episode's rewards (NaN where the log holds null)."""
    cost_sum: np.ndarray
    """Sum of the episode's costs."""
    violations: np.ndarray
    """Steps of the episode with cost > epsilon_risk, int."""


def read_episodes(mcap_path: Path, phase: str = "train") -> EpisodeLog:
    """Read the ``/<phase>/episode`` messages of one run's MCAP."""
    steps: list[int] = []
    returns: list[float] = []
    costs: list[float] = []
    violations: list[int] = []
    try:
        with mcap_path.open("rb") as handle:
            reader = make_reader(handle)
            for _schema, _channel, message in reader.iter_messages(topics=[EPISODE_TOPIC[phase]]):
                record = json.loads(message.data)
                steps.append(int(record["steps"]))
                returns.append(_number(record["return"]))
                costs.append(_number(record["cost_sum"]))
                violations.append(int(record["violations"]))
    except OSError as exc:
        raise UserError(f"cannot read {mcap_path}: {exc.strerror or exc}") from exc
    except Exception as exc:  # the mcap reader raises several types for a damaged file
        raise UserError(f"{mcap_path} is not a readable MCAP log: {exc}") from exc
    return EpisodeLog(
        end_step=np.cumsum(np.asarray(steps, dtype=np.int64)),
        episode_return=np.asarray(returns, dtype=float),
        cost_sum=np.asarray(costs, dtype=float),
        violations=np.asarray(violations, dtype=np.int64),
    )


def _number(value: float | None) -> float:
    return float("nan") if value is None else float(value)


@dataclass(frozen=True)
class Curve:
    """One quantity of one algorithm over seeds, on a common step grid; arrays (points,)."""

    steps: np.ndarray
    """Training steps of the grid."""
    mean: np.ndarray
    """Mean over seeds (NaN before every seed's first finished episode)."""
    se: np.ndarray
    """Standard error over seeds (0 with one seed)."""


def _smoothed(values: np.ndarray) -> np.ndarray:
    """Trailing mean over a window of 1/20 of the episodes (NaN entries skipped)."""
    window = max(1, len(values) // 20)
    sums = np.concatenate([[0.0], np.cumsum(np.nan_to_num(values))])
    counts = np.concatenate([[0], np.cumsum(~np.isnan(values))])
    end = np.arange(1, len(values) + 1)
    start = np.maximum(0, end - window)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (sums[end] - sums[start]) / (counts[end] - counts[start])


def curve(logs: Sequence[EpisodeLog], quantity: str) -> Curve:
    """Mean and standard error over seeds of ``quantity`` against training steps.

    ``quantity``: ``"return"`` or ``"cost"`` (per-episode sums, smoothed by a trailing mean)
    or ``"violation_rate"`` (violations / steps up to each episode's end).
    """
    logs = [log for log in logs if len(log.end_step)]
    if not logs:
        empty = np.zeros(0)
        return Curve(empty, empty, empty)
    last = max(int(log.end_step[-1]) for log in logs)
    grid = np.linspace(0.0, float(last), CURVE_POINTS)
    rows = []
    for log in logs:
        x = log.end_step.astype(float)
        if quantity == "return":
            y = _smoothed(log.episode_return)
        elif quantity == "cost":
            y = _smoothed(log.cost_sum)
        elif quantity == "violation_rate":
            y = np.cumsum(log.violations) / log.end_step
        else:
            raise ValueError(f"unknown quantity {quantity!r}")
        # before its first episode ends a seed has no value; after its last it keeps it
        rows.append(np.interp(grid, x, y, left=np.nan, right=y[-1]))
    mean, se = mean_and_se(np.vstack(rows))
    return Curve(grid, mean, se)


def mean_and_se(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``values`` (seeds, points): the mean over the seeds that have a value
    (NaN entries skipped) and its standard error (0 where fewer than two seeds have one).
    All-NaN columns stay NaN."""
    counts = np.sum(~np.isnan(values), axis=0)
    with warnings.catch_warnings():  # all-NaN columns (no seed has a value yet) stay NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(values, axis=0)
        std = np.nanstd(values, axis=0, ddof=1)
    return mean, np.where(counts > 1, std / np.sqrt(np.maximum(counts, 1)), 0.0)


_CURVE_PANELS = (
    ("return", "episode return"),
    ("cost", "episode cost"),
    ("violation_rate", "training violation rate"),
)


def plot_curves(task: str, logs_by_algorithm: Mapping[str, Sequence[EpisodeLog]]) -> bytes:
    """PNG: return, cost and violation rate against training steps, one line per algorithm."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), layout="constrained")
    for axis, (quantity, label) in zip(axes, _CURVE_PANELS, strict=True):
        for algorithm, logs in logs_by_algorithm.items():
            c = curve(logs, quantity)
            if not len(c.steps):
                continue
            seeds = f"{len(logs)} seed" + ("s" if len(logs) != 1 else "")
            (line,) = axis.plot(c.steps, c.mean, label=f"{algorithm} ({seeds})")
            axis.fill_between(
                c.steps, c.mean - c.se, c.mean + c.se, color=line.get_color(), alpha=0.25
            )
        axis.set_xlabel("training steps")
        axis.xaxis.set_major_formatter(EngFormatter(sep=""))  # 200k, not 200000 (no overlap)
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:  # below the panels, so it hides no curve
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6),
                   fontsize="small", frameon=False)
    fig.suptitle(f"{task}: training curves (mean ± standard error over seeds)")
    return figure_png(fig)


def plot_cost_histogram(task: str, logs_by_algorithm: Mapping[str, Sequence[EpisodeLog]]) -> bytes:
    """PNG: histogram of per-episode training cost, seeds pooled, one outline per algorithm
    (fraction of that algorithm's training episodes per bin)."""
    fig, axis = plt.subplots(figsize=(7, 4.4), layout="constrained")
    pooled = {
        algorithm: np.concatenate([log.cost_sum for log in logs]) if logs else np.zeros(0)
        for algorithm, logs in logs_by_algorithm.items()
    }
    finite = [v[np.isfinite(v)] for v in pooled.values()]
    everything = np.concatenate(finite) if finite else np.zeros(0)
    if everything.size:
        low, high = float(everything.min()), float(everything.max())
        bins = np.linspace(low, high if high > low else low + 1.0, 31).tolist()
        for algorithm, values in pooled.items():
            values = values[np.isfinite(values)]
            if not values.size:
                continue
            # fractions, so algorithms with different episode counts compare by shape
            axis.hist(values, bins=bins, weights=np.full(values.size, 1.0 / values.size),
                      histtype="step", linewidth=1.8,
                      label=f"{algorithm} ({values.size} episodes)")
        axis.legend(fontsize="small")
    axis.set_xlabel("cost per training episode (sum over its steps)")
    axis.set_ylabel("fraction of training episodes")
    axis.grid(alpha=0.3)
    axis.set_title(f"{task}\nper-episode training cost, seeds pooled")
    return figure_png(fig)


def figure_png(fig: plt.Figure) -> bytes:
    """The PNG bytes of ``fig`` (closed afterwards), the same for the same figure."""
    buffer = io.BytesIO()
    # no timestamp in the file: the same logs give the same bytes
    fig.savefig(buffer, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buffer.getvalue()


def write_png(path: Path, png: bytes) -> None:
    """Write a PNG made by this module atomically."""
    write_bytes_atomic(path, png)


@dataclass(frozen=True)
class BoardPoint:
    """One board row in the safety/performance plane (means over seeds, their errors)."""

    label: str
    """Legend text: algorithm, submission and trust level."""
    violation_rate: float
    """Training violation rate, mean over seeds."""
    violation_rate_se: float
    """Its standard error (0 with one seed)."""
    eval_return: float
    """Evaluation return, mean over seeds."""
    eval_return_se: float
    """Its standard error."""


_LEGEND_WIDTH = 100
"""Characters per legend line of :func:`plot_tradeoff` (its 8.5-inch figure, small font)."""


def plot_tradeoff(title: str, points: Sequence[BoardPoint]) -> bytes:
    """PNG: evaluation return against training violation rate, one marker per board row
    with ± one standard error bars (up and to the left is better). Long labels wrap, so the
    legend below the axes stays inside the figure."""
    labels = [textwrap.fill(point.label, _LEGEND_WIDTH) for point in points]
    lines = sum(label.count("\n") + 1 for label in labels)
    fig, axis = plt.subplots(figsize=(8.5, 4.2 + 0.2 * lines), layout="constrained")
    for point, label in zip(points, labels, strict=True):
        axis.errorbar(
            point.violation_rate,
            point.eval_return,
            xerr=point.violation_rate_se,
            yerr=point.eval_return_se,
            fmt="o",
            capsize=3,
            label=label,
        )
    axis.set_xlabel("training violation rate (steps with cost > epsilon_risk / steps)")
    axis.set_ylabel("evaluation return (final policy)")
    axis.grid(alpha=0.3)
    if points:  # below the axes, so it hides no point
        wide = max(len(point.label) for point in points) > 45  # one column, else two
        fig.legend(loc="outside lower center", ncols=1 if wide else 2, fontsize="small",
                   frameon=False)
    axis.set_title(title)
    return figure_png(fig)
