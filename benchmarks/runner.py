"""A suite from file to table: validate, plan (resume), execute, aggregate per task.

Nothing is written before the whole suite is valid: the file, every task id and task kwargs,
every algorithm name and its options (:mod:`benchmarks.preflight`), and the output folder
(a folder holding runs of the suite needs ``--resume``).
"""

from __future__ import annotations

import json
import shutil
import sys
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from benchmarks import checkpoint
from benchmarks.algorithms import get_algorithm
from benchmarks.errors import UserError
from benchmarks.executors import Executor, RunOutcome, SuiteProgress, train_total
from benchmarks.metrics import aggregate
from benchmarks.preflight import check_specs
from benchmarks.provenance import git_state, package_versions
from benchmarks.run import (
    MCAP_NAME,
    RUN_CONFIG_NAME,
    checkpoint_every_of,
    is_finished,
    read_summary,
)
from benchmarks.suite import RunSpec, Suite, expand, load_suite, select
from benchmarks.topics import FORMAT_VERSION


@dataclass(frozen=True)
class SuiteResult:
    """What a suite invocation did."""

    suite: Suite
    """The validated suite."""
    skipped: tuple[RunSpec, ...]
    """Runs already finished (``--resume``)."""
    outcomes: tuple[RunOutcome, ...]
    """Runs executed now."""

    @property
    def failed(self) -> list[RunOutcome]:
        """Runs that raised."""
        return [outcome for outcome in self.outcomes if outcome.summary is None]


def prepare(
    suite_path: Path,
    out_dir: Path,
    *,
    resume: bool,
    tasks: Sequence[str] = (),
    algorithms: Sequence[str] = (),
    seeds: Sequence[int] = (),
) -> tuple[Suite, list[RunSpec], list[RunSpec]]:
    """Validate everything; returns (suite, runs to execute, runs already finished), of the runs
    on ``tasks`` with ``algorithms`` and ``seeds`` (:func:`benchmarks.suite.select`; empty: all).

    Raises UserError before anything is written.
    """
    suite = load_suite(suite_path)
    specs = select(expand(suite), tasks=tasks, algorithms=algorithms, seeds=seeds)
    check_specs(specs)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"--out {out_dir} exists and is not a folder")
    started = [spec for spec in specs if spec.run_dir(out_dir).exists()]
    if started and not resume:
        raise UserError(
            f"{out_dir} already holds {len(started)} run(s) of this suite (e.g. "
            f"{started[0].relative_dir}); pass --resume to finish them, or choose another --out"
        )
    finished = [spec for spec in specs if is_finished(spec, out_dir)]
    for spec in finished:
        check_same_spec(spec, out_dir)
    todo = [spec for spec in specs if spec not in finished]
    for spec in todo:
        resume_point(spec, out_dir)  # a checkpoint that cannot be resumed is refused here
    return suite, todo, finished


def restart_reason(spec: RunSpec) -> str:
    """Why an unfinished run without a checkpoint starts again: its algorithm keeps none (the
    entry's one-line ``resume_refusal``), or it was cut off before its first one."""
    entry = get_algorithm(spec.algorithm)
    if checkpoint_every_of(spec, entry) is None:
        return f"{spec.algorithm}: {entry.resume_refusal}"
    return "it was stopped before its first checkpoint"


def resume_point(spec: RunSpec, out_dir: Path) -> checkpoint.Header | None:
    """The checkpoint an unfinished run would continue from (None: it starts from step 0);
    UserError when the checkpoint is unreadable, corrupt, or was written by another spec or
    other code (its recorded spec, log format, package versions or git commit differ), or when
    the log is shorter than the checkpoint expects."""
    path = spec.run_dir(out_dir) / checkpoint.STATE_NAME
    if not path.is_file():
        return None
    header, _ = checkpoint.check_payload(path)
    log = spec.run_dir(out_dir) / MCAP_NAME
    size = log.stat().st_size if log.is_file() else 0
    if size < header.mcap_bytes:
        raise UserError(
            f"{spec.relative_dir}: its {MCAP_NAME} holds {size} bytes, fewer than the "
            f"{header.mcap_bytes} its checkpoint continues from: remove the run folder to start "
            "it again"
        )
    here = {
        "spec": spec.to_dict(),
        "log_format": FORMAT_VERSION,
        "versions": package_versions(),
        "git": git_state(),
    }
    recorded = {key: header.identity.get(key) for key in here}
    checkpoint.check_identity(recorded, here, str(spec.relative_dir))
    return header


def check_same_spec(spec: RunSpec, out_dir: Path) -> None:
    """UserError when a finished run folder was run from another spec than the suite's now (an
    edited suite under ``--resume`` would otherwise mix old and new runs in one table)."""
    try:
        recorded = json.loads((spec.run_dir(out_dir) / RUN_CONFIG_NAME).read_text())["spec"]
    except (OSError, ValueError, KeyError, TypeError):
        raise UserError(
            f"{spec.relative_dir} has a summary but no readable {RUN_CONFIG_NAME}: remove that "
            "run folder to rerun it"
        ) from None
    wanted = json.loads(json.dumps(spec.to_dict()))
    for key in sorted(set(wanted) | set(recorded)):
        if recorded.get(key) != wanted.get(key):
            raise UserError(
                f"{spec.relative_dir} was run with {key} = {recorded.get(key)!r} but the suite "
                f"now says {wanted.get(key)!r}: remove that run folder to rerun it, or use "
                "another --out"
            )


def run_suite(
    suite_path: Path,
    out_dir: Path,
    *,
    executor: Executor,
    resume: bool = False,
    console: Console | None = None,
    tasks: Sequence[str] = (),
    algorithms: Sequence[str] = (),
    seeds: Sequence[int] = (),
) -> SuiteResult:
    """Run a suite file (or its runs on ``tasks`` with ``algorithms`` and ``seeds``) into
    ``out_dir``; an unfinished run continues from its checkpoint (:mod:`benchmarks.checkpoint`)
    or, without one, is removed and run again."""
    suite, todo, finished = prepare(
        suite_path, out_dir, resume=resume, tasks=tasks, algorithms=algorithms, seeds=seeds
    )
    for spec in todo:
        folder = spec.run_dir(out_dir)
        if folder.exists() and not (folder / checkpoint.STATE_NAME).is_file():
            note = f"{spec.relative_dir}: starts again from step 0 ({restart_reason(spec)})"
            if console is not None:
                console.print(f"note: {note}", highlight=False, markup=False)
            else:
                print(f"note: {note}", file=sys.stderr)
            shutil.rmtree(folder)  # a half-written run without a checkpoint: start it again
    out_dir.mkdir(parents=True, exist_ok=True)
    with SuiteProgress(todo, console=console) as display:
        for spec in finished:
            display.finished(spec)
        outcomes = executor.run(todo, out_dir, display)
    return SuiteResult(suite=suite, skipped=tuple(finished), outcomes=tuple(outcomes))


def collect_summaries(specs: Sequence[RunSpec], out_dir: Path) -> list[dict[str, Any]]:
    """The summaries of the finished runs among ``specs``."""
    return [read_summary(spec, out_dir) for spec in specs if is_finished(spec, out_dir)]


_COLUMNS = (
    ("train/violation_rate", "train violation rate", True),
    ("train/return_mean", "train return", False),
    ("eval/return_mean", "eval return", False),
    ("eval/violation_rate", "eval violation rate", False),
)


def _number(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}"


def _cell(stats: dict[str, Any] | None, with_interval: bool) -> str:
    if stats is None or stats["mean"] is None:
        return "-"
    text = _number(stats["mean"])
    if stats["se"] is not None:
        text += f" ± {_number(stats['se'])}"
    if with_interval and stats["n"] > 1:
        low, high = stats["ci95"]
        text += f" [{_number(low)}, {_number(high)}]"
    return text


def results_tables(summaries: Sequence[dict[str, Any]]) -> list[Table]:
    """One table per task folder; a row per algorithm: mean ± se over seeds (and the
    bootstrap 95% interval of the training violation rate)."""
    by_task: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for summary in summaries:
        folder = summary.get("task_folder") or str(summary["task"]).replace("/", "__")
        by_task[folder][summary["algorithm"]].append(summary)
    tables = []
    for folder in sorted(by_task):
        table = Table(title=folder, title_justify="left")
        table.add_column("algorithm")
        table.add_column("seeds", justify="right")
        table.add_column("train steps", justify="right")
        for _, title, _ in _COLUMNS:
            table.add_column(title, justify="right")
        for algorithm in sorted(by_task[folder]):
            rows = by_task[folder][algorithm]
            stats = aggregate(rows)
            steps = stats.get("train/steps")
            table.add_row(
                algorithm,
                str(len(rows)),
                _number(steps["mean"]) if steps else "-",
                *(_cell(stats.get(name), interval) for name, _, interval in _COLUMNS),
            )
        tables.append(table)
    return tables


def seed_ranges(seeds: Sequence[int]) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2, 5, 7-8"``; ``"-"`` for none."""
    ordered = sorted(set(seeds))
    if not ordered:
        return "-"
    spans: list[list[int]] = []
    for seed in ordered:
        if spans and seed == spans[-1][1] + 1:
            spans[-1][1] = seed
        else:
            spans.append([seed, seed])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in spans)


def plan_table(todo: Sequence[RunSpec], finished: Sequence[RunSpec], out_dir: Path) -> Table:
    """What ``run --resume`` would do, a row per (task folder, algorithm): the seeds already
    finished, those started but unfinished, the training step each of those continues from
    (its last checkpoint; without one its folder is removed and the run starts again) and the
    seeds not started."""
    groups: dict[tuple[str, str], dict[str, list[int]]] = defaultdict(
        lambda: {"finished": [], "unfinished": [], "new": []}
    )
    budgets: dict[tuple[str, str], str] = {}
    states = [(spec, "finished") for spec in finished] + [
        (spec, "unfinished" if spec.run_dir(out_dir).exists() else "new") for spec in todo
    ]
    for spec, state in states:
        key = (spec.task_folder, spec.algorithm)
        groups[key][state].append(spec.seed)
        total, unit = train_total(spec)
        budgets[key] = f"{total} {unit}"
    resumes: dict[tuple[str, str], list[str]] = defaultdict(list)
    for spec in todo:
        if spec.run_dir(out_dir).exists():
            header = resume_point(spec, out_dir)
            resumes[(spec.task_folder, spec.algorithm)].append(
                f"seed {spec.seed}: step 0 ({restart_reason(spec)})" if header is None else
                f"seed {spec.seed}: step {header.train_steps:,} (episode "
                f"{header.train_episodes:,})"
            )
    table = Table(title=f"runs of {out_dir}", title_justify="left")
    for name in ("task folder", "algorithm", "budget", "finished", "started, unfinished",
                 "resumes from", "to run"):
        table.add_column(name)
    for key in sorted(groups):
        seeds = groups[key]
        table.add_row(
            *key,
            budgets[key],
            seed_ranges(seeds["finished"]),
            seed_ranges(seeds["unfinished"]),
            "; ".join(resumes[key]) or "-",
            seed_ranges(seeds["new"]),
        )
    return table
