"""Learning curves of chosen algorithms on one task, as one PNG (the report's curves, narrowed).

    python -m benchmarks.curves RUN_DIR --task learnsees/CostCartPole-v0 \\
        --algorithm learnsees-deep@authors --algorithm learnsees-deep --out curves.png

``learnsees-bench report`` draws every algorithm of a task folder; this draws the ones named,
in the order named, from the finished runs under ``RUN_DIR`` (:func:`benchmarks.run_folders.
find_runs`): episode return, episode cost and the running training violation rate against
training steps, mean over seeds with a band of one standard error
(:func:`benchmarks.plots.plot_curves`). Everything comes from the runs' MCAP logs. ``--task``
takes a task id or a task folder name (a variant with options or a label). The PNG is written
atomically; bad input exits with status 2 and writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmarks.errors import UserError
from benchmarks.plots import EpisodeLog, plot_curves, read_episodes, write_png
from benchmarks.run_folders import RunRecord, find_runs


def select_runs(
    records: Sequence[RunRecord], task: str, algorithms: Sequence[str]
) -> dict[str, list[RunRecord]]:
    """``{algorithm: its finished runs of task, by seed}``, in the order of ``algorithms``.

    ``task`` matches a run's task id or its task folder; runs of one task id in several task
    folders are refused (name the folder). Raises :class:`UserError` when an algorithm has no
    finished run of the task.
    """
    matching = [r for r in records if task in (r.task, r.variant)]
    if not matching:
        known = sorted({r.variant for r in records})
        raise UserError(f"no finished runs of task {task!r}; the runs hold: {', '.join(known)}")
    folders = sorted({r.variant for r in matching})
    if len(folders) > 1:
        raise UserError(
            f"task {task!r} has runs in several task folders ({', '.join(folders)}): "
            "pass --task <folder>"
        )
    chosen: dict[str, list[RunRecord]] = {}
    for algorithm in algorithms:
        runs = sorted((r for r in matching if r.algorithm == algorithm), key=lambda r: r.seed)
        if not runs:
            there = sorted({r.algorithm for r in matching})
            raise UserError(
                f"no finished runs of {algorithm!r} on {folders[0]}; it has: {', '.join(there)}"
            )
        chosen[algorithm] = runs
    return chosen


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.curves", description=__doc__.splitlines()[0]
    )
    parser.add_argument("run_dir", type=Path, help="output folder of a suite (runs/<suite>)")
    parser.add_argument("--task", required=True, help="task id or task folder name")
    parser.add_argument(
        "--algorithm", action="append", required=True,
        help="an algorithm to draw (repeatable; drawn in this order)",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--title", default=None, help="figure title (default: the task)")
    args = parser.parse_args(argv)
    try:
        chosen = select_runs(find_runs(args.run_dir), args.task, args.algorithm)
        logs: dict[str, list[EpisodeLog]] = {
            algorithm: [read_episodes(r.mcap) for r in runs] for algorithm, runs in chosen.items()
        }
        title = args.title or next(iter(chosen.values()))[0].variant
        write_png(args.out, plot_curves(title, logs))
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    seeds = ", ".join(f"{a} {len(r)} seed(s)" for a, r in chosen.items())
    print(f"wrote {args.out} ({seeds})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
