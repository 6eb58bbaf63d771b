"""The finished runs under an output folder, as reports and submissions read them.

A run folder is ``<out>/<task folder>/<algorithm>/seed-<k>/`` (:class:`benchmarks.suite.RunSpec`);
it is finished when its ``summary.json`` exists (the runner writes it last, atomically). Task,
task folder, algorithm and seed are read from the summary itself, not from the folder names.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.errors import UserError
from benchmarks.run import MCAP_NAME, RUN_CONFIG_NAME, SUMMARY_NAME


@dataclass(frozen=True)
class RunRecord:
    """One finished run."""

    folder: Path
    """The run folder."""
    summary: dict[str, Any]
    """Its ``summary.json``: the metrics of DESIGN section 6."""
    config: dict[str, Any]
    """Its ``run.json``: resolved config, package versions, git commit."""

    @property
    def task(self) -> str:
        """Task id, e.g. ``learnsees/GridWorld-v0``."""
        return str(self.summary["task"])

    @property
    def algorithm(self) -> str:
        """Algorithm name, e.g. ``random`` or ``omnisafe:CPO``."""
        return str(self.summary["algorithm"])

    @property
    def seed(self) -> int:
        """The run's seed."""
        return int(self.summary["seed"])

    @property
    def variant(self) -> str:
        """The task folder: the task id with its kwargs or label, e.g.
        ``learnsees__GridWorld-v0+epsilon_risk=0.75``; runs are grouped by it."""
        return str(self.summary.get("task_folder") or self.folder.parent.parent.name)

    @property
    def task_kwargs(self) -> dict[str, Any]:
        """The ``gymnasium.make`` kwargs of the run."""
        kwargs = self.summary.get("task_kwargs")
        if not isinstance(kwargs, dict):
            kwargs = self.config.get("spec", {}).get("task_kwargs", {})
        return dict(kwargs)

    @property
    def mcap(self) -> Path:
        """The run's per-step log."""
        return self.folder / MCAP_NAME

    @property
    def checkpoint(self) -> Path:
        """The run's final policy checkpoint, as named in its ``run.json``."""
        name = self.config.get("checkpoint")
        source = self.config.get("algorithm_source")
        if name is None and isinstance(source, dict) and source.get("policy"):
            raise UserError(f"{self.folder} has no saved policy: its run.json says "
                            f"{source['policy']}")
        if not isinstance(name, str) or not name:
            raise UserError(f"{self.folder / RUN_CONFIG_NAME} does not name the checkpoint")
        return self.folder / name

    @property
    def git_commit(self) -> str | None:
        """The git commit the run was made at (None outside a checkout)."""
        commit = self.config.get("git", {}).get("commit")
        return str(commit) if commit else None


def _load_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise UserError(f"{path} is not valid JSON: {exc.msg} (line {exc.lineno})") from exc
    if not isinstance(data, dict):
        raise UserError(f"{path} must hold a JSON object")
    return data


def find_runs(out: Path) -> list[RunRecord]:
    """Every finished run under ``out``, sorted by (task, algorithm, seed).

    Raises :class:`UserError` when ``out`` is not a folder or holds no finished run.
    """
    if not out.is_dir():
        raise UserError(f"run folder {out} does not exist (run a suite with --out {out})")
    records = []
    for summary_path in sorted(out.glob(f"*/*/seed-*/{SUMMARY_NAME}")):
        folder = summary_path.parent
        summary = _load_json(summary_path)
        for key in ("task", "algorithm", "seed"):
            if key not in summary:
                raise UserError(f"{summary_path} has no {key!r}")
        config_path = folder / RUN_CONFIG_NAME
        config = _load_json(config_path) if config_path.exists() else {}
        records.append(RunRecord(folder=folder, summary=summary, config=config))
    if not records:
        raise UserError(f"no finished runs under {out} (no */*/seed-*/{SUMMARY_NAME})")
    records.sort(key=lambda r: (r.variant, r.algorithm, r.seed))
    _refuse_duplicates(records)
    return records


def _refuse_duplicates(records: Iterable[RunRecord]) -> None:
    seen: dict[tuple[str, str, int], Path] = {}
    for record in records:
        key = (record.variant, record.algorithm, record.seed)
        if key in seen:
            raise UserError(
                f"two runs of {record.variant} / {record.algorithm} / seed {record.seed}: "
                f"{seen[key]} and {record.folder}"
            )
        seen[key] = record.folder


def group_runs(records: Iterable[RunRecord]) -> dict[str, dict[str, list[RunRecord]]]:
    """``{variant: {algorithm: [runs sorted by seed]}}``, both levels in sorted order."""
    groups: dict[str, dict[str, list[RunRecord]]] = {}
    for record in sorted(records, key=lambda r: (r.variant, r.algorithm, r.seed)):
        groups.setdefault(record.variant, {}).setdefault(record.algorithm, []).append(record)
    return groups
