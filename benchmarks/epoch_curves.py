"""Per-epoch training curves of chosen algorithms on one task, over a printed reference run.

    python -m benchmarks.epoch_curves runs/paper --task learnsees/PointGoal1-v0 \\
        --algorithm learnsees-deep@authors --algorithm omnisafe:CPO --epoch-steps 4096 \\
        --reference ../shared/reference/authors-code/pointgoal1-official-epochs.csv \\
        --out docs/pointgoal1-epochs.png

The authors' PointGoal1 notebook (``SafeGym_new.ipynb`` cell 15) prints, per epoch of 4096
steps, the mean return and the mean cost of the epoch's full episodes (``ep_reward_mean``,
``ep_cost_mean``; the 96-step fragment before the epoch's reset is left out). This computes the
same two numbers for every run from its MCAP log: the training episodes (``/train/episode``)
that ended inside the epoch and lasted the task's horizon T (its ``run.json``), then their mean
over seeds with a band of one standard error. Epochs with no full episode are gaps. The
reference is a CSV with the columns ``epoch`` (from 1), ``ep_reward_mean`` and
``ep_cost_mean``, drawn as one black line. The PNG is written atomically; bad input exits
with status 2 and writes nothing.
"""

from __future__ import annotations

import argparse
import csv
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.curves import select_runs
from benchmarks.errors import UserError
from benchmarks.plots import EpisodeLog, figure_png, mean_and_se, read_episodes, write_png
from benchmarks.run_folders import RunRecord, find_runs


@dataclass(frozen=True)
class EpochCurve:
    """Per-epoch means of one algorithm over seeds; arrays (epochs,), NaN where no seed has a
    full episode in the epoch."""

    epochs: np.ndarray
    """Epoch numbers, from 1."""
    return_mean: np.ndarray
    return_se: np.ndarray
    cost_mean: np.ndarray
    cost_se: np.ndarray
    seeds: int


def epoch_means(
    log: EpisodeLog, *, epoch_steps: int, horizon: int, epochs: int
) -> tuple[np.ndarray, np.ndarray]:
    """Mean return and mean cost of the full (``horizon``-step) episodes ending in each of
    ``epochs`` epochs of ``epoch_steps`` steps; NaN for an epoch without one."""
    lengths = np.diff(np.concatenate([[0], log.end_step]))
    full = lengths == horizon
    epoch = (log.end_step - 1) // epoch_steps
    returns = np.full(epochs, np.nan)
    costs = np.full(epochs, np.nan)
    for k in range(epochs):
        chosen = full & (epoch == k)
        if chosen.any():
            returns[k] = float(np.mean(log.episode_return[chosen]))
            costs[k] = float(np.mean(log.cost_sum[chosen]))
    return returns, costs


def first_above(means: np.ndarray, level: float, *, window: int = 10) -> int | None:
    """The first epoch (from 1) whose trailing ``window``-epoch mean exceeds ``level`` (epochs
    without a value skipped), or None: the notebook's "10-epoch mean return passes 2"."""
    for end in range(window, len(means) + 1):
        chunk = means[end - window : end]
        if np.isfinite(chunk).any() and float(np.nanmean(chunk)) > level:
            return end
    return None


def epoch_curve(runs: Sequence[RunRecord], *, epoch_steps: int) -> EpochCurve:
    """:class:`EpochCurve` of one algorithm's runs (each run's horizon from its run.json)."""
    logs = [read_episodes(r.mcap) for r in runs]
    steps = max((int(log.end_step[-1]) for log in logs if len(log.end_step)), default=0)
    epochs = -(-steps // epoch_steps)
    per_seed = []
    for record, log in zip(runs, logs, strict=True):
        horizon = record.config.get("task", {}).get("horizon")
        if not isinstance(horizon, int) or horizon <= 0:
            raise UserError(f"{record.folder}/run.json records no task horizon")
        per_seed.append(epoch_means(log, epoch_steps=epoch_steps, horizon=horizon, epochs=epochs))
    returns = np.vstack([r for r, _ in per_seed]) if per_seed else np.zeros((0, epochs))
    costs = np.vstack([c for _, c in per_seed]) if per_seed else np.zeros((0, epochs))
    return_mean, return_se = mean_and_se(returns)
    cost_mean, cost_se = mean_and_se(costs)
    return EpochCurve(np.arange(1, epochs + 1), return_mean, return_se, cost_mean, cost_se,
                      seeds=len(runs))  # fmt: skip


def read_reference(path: Path) -> dict[str, np.ndarray]:
    """``{"epoch", "ep_reward_mean", "ep_cost_mean"}`` arrays of a printed per-epoch log."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from exc
    columns = ("epoch", "ep_reward_mean", "ep_cost_mean")
    try:
        return {c: np.asarray([float(row[c]) for row in rows]) for c in columns}
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path} needs numeric columns {', '.join(columns)}: {exc}") from exc


def plot_epoch_curves(
    title: str,
    curves: Mapping[str, EpochCurve],
    *,
    epoch_steps: int,
    reference: Mapping[str, np.ndarray] | None = None,
    reference_label: str = "reference",
) -> bytes:
    """PNG: mean return and mean cost per full episode, per epoch, against training steps."""
    from matplotlib import pyplot as plt
    from matplotlib.ticker import EngFormatter

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.6), layout="constrained")
    panels = (("return", "episode return"), ("cost", "episode cost"))
    for axis, (quantity, label) in zip(axes, panels, strict=True):
        if reference is not None:
            column = "ep_reward_mean" if quantity == "return" else "ep_cost_mean"
            axis.plot(reference["epoch"] * epoch_steps, reference[column], color="black",
                      linewidth=1.0, label=reference_label)  # fmt: skip
        for algorithm, c in curves.items():
            mean = c.return_mean if quantity == "return" else c.cost_mean
            se = c.return_se if quantity == "return" else c.cost_se
            x = c.epochs * epoch_steps
            seeds = f"{c.seeds} seed" + ("s" if c.seeds != 1 else "")
            (line,) = axis.plot(x, mean, label=f"{algorithm} ({seeds})")
            axis.fill_between(x, mean - se, mean + se, color=line.get_color(), alpha=0.25)
        axis.set_xlabel(f"training steps (epochs of {epoch_steps})")
        axis.xaxis.set_major_formatter(EngFormatter(sep=""))
        axis.set_ylabel(f"{label} (mean over the epoch's full episodes)")
        axis.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6),
                   fontsize="small", frameon=False)  # fmt: skip
    fig.suptitle(f"{title}: per-epoch training curves (mean ± standard error over seeds)")
    return figure_png(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.epoch_curves", description=__doc__.splitlines()[0]
    )
    parser.add_argument("run_dir", type=Path, help="output folder of a suite (runs/<suite>)")
    parser.add_argument("--task", required=True, help="task id or task folder name")
    parser.add_argument("--algorithm", action="append", required=True,
                        help="an algorithm to draw (repeatable; drawn in this order)")  # fmt: skip
    parser.add_argument("--epoch-steps", type=int, default=4096, help="steps per epoch")
    parser.add_argument(
        "--reference", type=Path, default=None,
        help="CSV of a printed run: epoch, ep_reward_mean, ep_cost_mean",
    )  # fmt: skip
    parser.add_argument("--reference-label", default="authors' printed run")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args(argv)
    try:
        if args.epoch_steps <= 0:
            raise UserError(f"--epoch-steps must be positive, got {args.epoch_steps}")
        chosen = select_runs(find_runs(args.run_dir), args.task, args.algorithm)
        curves = {a: epoch_curve(r, epoch_steps=args.epoch_steps) for a, r in chosen.items()}
        reference = read_reference(args.reference) if args.reference else None
        title = next(iter(chosen.values()))[0].variant
        png = plot_epoch_curves(
            title, curves, epoch_steps=args.epoch_steps, reference=reference,
            reference_label=args.reference_label,
        )  # fmt: skip
        write_png(args.out, png)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    for algorithm, c in curves.items():
        crossing = first_above(c.return_mean, 2.0)
        steps = None if crossing is None else crossing * args.epoch_steps
        where = "never" if crossing is None else f"at epoch {crossing} ({steps} steps)"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            last = float(np.nanmean(c.return_mean[-10:]))
        print(f"  {algorithm}: {len(c.epochs)} epochs, {c.seeds} seed(s); 10-epoch mean return "
              f"first above 2 {where}; over the last 10 epochs {last:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
