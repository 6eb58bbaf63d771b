"""Leaderboard submissions: one run folder, frozen into a JSON file on the board.

``learnsees-bench submit RUN_DIR --name NAME`` writes ``<board>/submissions/<id>.json`` holding,
per (task folder, algorithm): the seeds' ``summary.json`` and ``run.json``, the sha256,
size and location of each seed's MCAP log, policy checkpoint and ``run.json`` (file roles
``mcap``, ``checkpoint``, ``run_json``), of its ``policy.onnx`` where the run wrote one (role
``onnx``) or of the record of why it has none (``onnx_absent``), and the aggregates
across seeds (:func:`benchmarks.metrics.aggregate`). The file is validated against
``leaderboard/submission.schema.json`` before it is written (atomically).

The logs themselves stay where they are (``logs`` records the run folder relative to the
board) unless ``copy_logs`` puts a copy of them into ``<board>/logs/<id>/``: small logs can
travel with the board, large ones stay outside it with only their hashes inside. A log pack
(:mod:`benchmarks.packs`) carries them elsewhere; ``logs_pack_url`` (optional) says where
anyone can download it, and the board page links it.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import Any

import jsonschema

from benchmarks.admission import unregistered
from benchmarks.atomic import write_text_atomic
from benchmarks.errors import UserError
from benchmarks.metrics import aggregate
from benchmarks.onnx_policy import ABSENT_NAME, ONNX_NAME
from benchmarks.run_folders import RUN_CONFIG_NAME, SUMMARY_NAME, RunRecord, find_runs
from benchmarks.suite import (
    check_algorithm_names,
    check_seed_names,
    check_task_names,
    task_named,
)

SCHEMA_VERSION = 1
SCHEMA_PATH = Path(__file__).resolve().parents[1] / "leaderboard" / "submission.schema.json"
SUBMISSIONS = "submissions"
LOGS = "logs"
DEFAULT_BOARD = Path("leaderboard")
_CHUNK = 1 << 20


@cache
def schema() -> dict[str, Any]:
    """The submission JSON schema (``leaderboard/submission.schema.json``)."""
    loaded: dict[str, Any] = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    return loaded


def schema_error(submission: Any) -> str | None:
    """One line naming where ``submission`` breaks the schema, or None if it conforms."""
    validator = jsonschema.Draft202012Validator(
        schema(), format_checker=jsonschema.Draft202012Validator.FORMAT_CHECKER
    )
    error = jsonschema.exceptions.best_match(validator.iter_errors(submission))
    if error is None:
        return None
    where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
    message = error.message if len(error.message) <= 160 else error.message[:157] + "..."
    return f"at {where}: {message}"


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while block := handle.read(_CHUNK):
            digest.update(block)
    return digest.hexdigest()


def file_record(root: Path, path: Path) -> dict[str, Any]:
    """``{"path", "sha256", "bytes"}`` of ``path``, its location relative to ``root``."""
    if not path.is_file():
        raise UserError(f"{path} is missing: a submitted run needs its log and checkpoint")
    return {
        "path": path.relative_to(root).as_posix(),
        "sha256": sha256_file(path),
        "bytes": path.stat().st_size,
    }


OPTIONAL_FILES = {"onnx": ONNX_NAME, "onnx_absent": ABSENT_NAME}
"""File roles a seed has where its run folder holds the file (runs made before them: none)."""


def seed_files(root: Path, record: RunRecord) -> dict[str, dict[str, Any]]:
    """A seed's ``files``: its log, checkpoint and ``run.json``, and the optional files."""
    files = {
        "mcap": file_record(root, record.mcap),
        "checkpoint": file_record(root, record.checkpoint),
        "run_json": file_record(root, record.folder / RUN_CONFIG_NAME),
    }
    for role, name in OPTIONAL_FILES.items():
        if (record.folder / name).is_file():
            files[role] = file_record(root, record.folder / name)
    return files


def build_entries(records: Iterable[RunRecord], root: Path) -> list[dict[str, Any]]:
    """The submission's ``entries``: seeds grouped by (task folder, algorithm)."""
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for record in records:
        groups.setdefault((record.variant, record.algorithm), []).append(record)
    entries = []
    for (variant, algorithm), runs in sorted(groups.items()):
        runs.sort(key=lambda r: r.seed)
        summaries = [r.summary for r in runs]
        risks = {float(s["epsilon_risk"]) for s in summaries}
        if len(risks) != 1:
            raise UserError(f"{variant} / {algorithm}: seeds disagree on epsilon_risk {risks}")
        seeds = [
            {
                "seed": r.seed,
                "folder": r.folder.relative_to(root).as_posix(),
                "summary": r.summary,
                "config": r.config,
                "files": seed_files(root, r),
            }
            for r in runs
        ]
        entries.append(
            {
                "task": runs[0].task,
                "variant": variant,
                "task_kwargs": runs[0].task_kwargs,
                "algorithm": algorithm,
                "epsilon_risk": risks.pop(),
                "aggregates": aggregate(summaries),
                "seeds": seeds,
            }
        )
    return entries


def slug(name: str) -> str:
    """Lower-case letters, digits and single dashes: ``"Team A / PPO"`` -> ``"team-a-ppo"``."""
    text = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    return text[:60] or "submission"


def submission_id(name: str, entries: list[dict[str, Any]]) -> str:
    """The name's slug and 10 hex digits of the entries' content (same runs, same id)."""
    digest = hashlib.sha256(json.dumps(entries, sort_keys=True).encode()).hexdigest()
    return f"{slug(name)}-{digest[:10]}"


def _relative_location(target: Path, board: Path) -> str:
    return Path(os.path.relpath(target.resolve(), board.resolve())).as_posix()


def build_submission(
    run_dir: Path,
    *,
    name: str,
    board: Path,
    label: str | None = None,
    tasks: Sequence[str] = (),
    algorithms: Sequence[str] = (),
    seeds: Sequence[int] = (),
    logs_pack_url: str | None = None,
) -> dict[str, Any]:
    """The submission of ``run_dir`` to ``board`` (not written): every run, or the runs on one
    of ``tasks`` (ids, or names without the namespace) by one of ``algorithms`` with one of
    ``seeds``; ``logs_pack_url``: where its log pack will be (an http(s) URL)."""
    name = name.strip()
    if not name or len(name) > 80 or not name.isprintable():
        raise UserError("--name must be 1 to 80 printable characters")
    records = find_runs(run_dir)
    check_task_names(tasks, sorted({record.task for record in records}),
                     missing=f"has no finished run in {run_dir}")  # fmt: skip
    records = [record for record in records if task_named(record.task, tasks)]
    on_tasks = f" on {', '.join(tasks)}" if tasks else ""
    check_algorithm_names(algorithms, sorted({record.algorithm for record in records}),
                          missing=f"has no finished run in {run_dir}{on_tasks}")  # fmt: skip
    records = [record for record in records if not algorithms or record.algorithm in algorithms]
    by = on_tasks + (f" by {', '.join(algorithms)}" if algorithms else "")
    check_seed_names(seeds, sorted({record.seed for record in records}),
                     missing=f"has no finished run in {run_dir}{by}")  # fmt: skip
    records = [record for record in records if not seeds or record.seed in seeds]
    folders = {record.folder.parents[1].name for record in records}
    algorithm_folders = {record.folder.parent.name for record in records}
    unfinished = sorted(
        folder for folder in run_dir.glob("*/*/seed-*")
        if folder.is_dir() and not (folder / SUMMARY_NAME).exists()
        and (not tasks or folder.parents[1].name in folders)
        and (not algorithms or folder.parent.name in algorithm_folders)
        and (not seeds or folder.name in {f"seed-{seed}" for seed in seeds})
    )  # fmt: skip
    if unfinished:
        raise UserError(
            f"{len(unfinished)} unfinished run(s) in {run_dir} (e.g. "
            f"{unfinished[0].relative_to(run_dir)}): finish them with run --resume, or remove "
            "them; a submission holds every run of its folder (or of its --task, --algorithm "
            "and --seed)"
        )
    entries = build_entries(records, run_dir)
    first = records[0].config
    submission: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "id": submission_id(name, entries),
        "name": name,
        "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "logs": _relative_location(run_dir, board),
        "git_commits": sorted({r.git_commit or "unknown" for r in records}),
        "versions": dict(first.get("versions", {})),
        "entries": entries,
    }
    if label:
        submission["label"] = label
    if logs_pack_url is not None:
        if not re.fullmatch(r"https?://\S+", logs_pack_url):
            raise UserError(f"--pack-url must be an http:// or https:// URL, got {logs_pack_url!r}")
        submission["logs_pack_url"] = logs_pack_url
    return submission


def _copy_logs(submission: dict[str, Any], run_dir: Path, board: Path) -> None:
    """Copy every hashed file into ``<board>/logs/<id>/`` and point ``logs`` there."""
    target = board / LOGS / submission["id"]
    for entry in submission["entries"]:
        for seed in entry["seeds"]:
            for record in seed["files"].values():
                source = run_dir / record["path"]
                destination = target / record["path"]
                destination.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(dir=destination.parent, suffix=".tmp")
                os.close(fd)
                shutil.copyfile(source, tmp)
                os.replace(tmp, destination)
    submission["logs"] = f"{LOGS}/{submission['id']}"


def submit(
    run_dir: Path,
    *,
    name: str,
    board: Path = DEFAULT_BOARD,
    label: str | None = None,
    copy_logs: bool = False,
    tasks: Sequence[str] = (),
    algorithms: Sequence[str] = (),
    seeds: Sequence[int] = (),
    logs_pack_url: str | None = None,
) -> Path:
    """Write the submission of ``run_dir`` (or of its runs on ``tasks`` by ``algorithms`` with
    ``seeds``) into ``board``; returns the submission's path. ``logs_pack_url``: see
    :func:`build_submission`."""
    submission = build_submission(
        run_dir,
        name=name,
        board=board,
        label=label,
        tasks=tasks,
        algorithms=algorithms,
        seeds=seeds,
        logs_pack_url=logs_pack_url,
    )
    path = board / SUBMISSIONS / f"{submission['id']}.json"
    if path.exists():
        raise UserError(f"these runs are already on the board as {path}")
    problem = schema_error(submission)
    if problem is not None:
        raise UserError(f"the submission of {run_dir} does not fit the schema {problem}")
    unknown = unregistered(submission)
    if unknown is not None:  # verify and leaderboard would refuse it: say so now
        raise UserError(f"cannot submit {run_dir}: {unknown}")
    if copy_logs:
        _copy_logs(submission, run_dir, board)
    write_text_atomic(path, json.dumps(submission, indent=1, sort_keys=True) + "\n")
    return path
