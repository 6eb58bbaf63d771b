"""The ``report``, ``submit``, ``verify``, ``pack`` and ``leaderboard`` commands, and executor
choice.

Thin: each command parses its options and calls one function of :mod:`benchmarks.report`,
:mod:`benchmarks.submission`, :mod:`benchmarks.verify`, :mod:`benchmarks.packs` or
:mod:`benchmarks.leaderboard`.
:mod:`benchmarks.cli` registers them; their errors are UserErrors, which it prints as one
``error: ...`` line with exit status 2.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from benchmarks.errors import UserError

DEFAULT_BOARD = Path("leaderboard")
EXECUTORS = ("local", "ray")

_BOARD_OPTION = typer.Option("--board", help="Leaderboard folder (holds submissions/).")
_RERUN_WORKERS = typer.Option(
    "--workers", help="With --rerun: reruns of a submission at a time, one process each."
)


def _console() -> Console:
    console = Console()
    return console if console.is_terminal else Console(width=200)


def make_executor(name: str, workers: int | None, address: str | None) -> Any:
    """The executor ``run --executor NAME`` asks for."""
    if name == "local":
        if address is not None:
            raise UserError("--address is for --executor ray")
        from benchmarks.executors import LocalExecutor

        return LocalExecutor(workers)
    if name == "ray":
        from benchmarks.ray_executor import RayExecutor

        return RayExecutor(address, num_cpus=workers)
    raise UserError(f"unknown executor {name!r}; choose one of: {', '.join(EXECUTORS)}")


def report(
    run_dir: Annotated[Path, typer.Argument(help="Output folder of a suite (its --out).")],
) -> None:
    """Per task: Markdown/CSV tables and PNG plots from the MCAP logs, in RUN_DIR/report/."""
    from benchmarks.report import REPORT_FOLDER, write_report

    console = _console()
    for task in write_report(run_dir):
        console.print(task.rich())
    console.print(f"report written to {run_dir / REPORT_FOLDER}")


def submit(
    run_dir: Annotated[Path, typer.Argument(help="Output folder of a suite (its --out).")],
    name: Annotated[str, typer.Option("--name", help="Name shown on the board.")],
    board: Annotated[Path, _BOARD_OPTION] = DEFAULT_BOARD,
    label: Annotated[
        str | None, typer.Option(help="Note shown with the name, e.g. 'short budget'.")
    ] = None,
    copy_logs: Annotated[
        bool,
        typer.Option(
            "--copy-logs", help="Copy the logs and checkpoints into <board>/logs/<id>/."
        ),
    ] = False,
    task: Annotated[
        list[str] | None,
        typer.Option(
            "--task",
            help=(
                "Submit only this task's runs (id or name without 'learnsees/'; repeatable), "
                "e.g. the finished tasks of a suite still running others."
            ),
        ),
    ] = None,
    algorithm: Annotated[
        list[str] | None,
        typer.Option(
            "--algorithm",
            help=(
                "Submit only this algorithm's runs (repeatable), e.g. the finished groups of "
                "a task whose other algorithms are still running more seeds."
            ),
        ),
    ] = None,
    seed: Annotated[
        list[int] | None,
        typer.Option(
            "--seed",
            help=(
                "Submit only this seed's runs (repeatable), e.g. the seeds finished so far of "
                "a suite still running more; the board shows each entry's number of seeds."
            ),
        ),
    ] = None,
    pack_url: Annotated[
        str | None,
        typer.Option(
            "--pack-url",
            help=(
                "http(s) URL where the submission's log pack (learnsees-bench pack) will be "
                "downloadable; the board page links it."
            ),
        ),
    ] = None,
) -> None:
    """Write a submission of RUN_DIR's runs into <board>/submissions/<id>.json; every run
    (of the --task, --algorithm and --seed) must be finished."""
    from benchmarks.submission import submit as write_submission

    path = write_submission(
        run_dir,
        name=name,
        board=board,
        label=label,
        copy_logs=copy_logs,
        tasks=task or (),
        algorithms=algorithm or (),
        seeds=seed or (),
        logs_pack_url=pack_url,
    )
    print(f"submitted {path}; check it with: learnsees-bench verify {path}")


def verify(
    submissions: Annotated[
        list[Path] | None,
        typer.Argument(help="Submission files (default: every one on the board)."),
    ] = None,
    rerun: Annotated[
        bool, typer.Option("--rerun", help="Re-execute one seed per entry and compare.")
    ] = False,
    strict: Annotated[
        bool, typer.Option("--strict", help="Refuse submissions whose logs are absent.")
    ] = False,
    board: Annotated[Path, _BOARD_OPTION] = DEFAULT_BOARD,
    logs: Annotated[
        str | None,
        typer.Option(
            help=(
                "Where the logs are, if not where the submission says: a folder, or a log "
                "pack (a file, or an http(s) URL read as a stream)."
            )
        ),
    ] = None,
    workers: Annotated[int, _RERUN_WORKERS] = 1,
    onnx: Annotated[
        bool,
        typer.Option(
            "--onnx",
            help="Re-evaluate every seed from its policy.onnx with onnxruntime, importing "
            "nothing of the algorithm.",
        ),
    ] = False,
) -> None:
    """Check submissions against their logs; print each one's trust level.

    A mismatch is refused with one line and exit status 2. Nothing on the board is written.
    """
    from benchmarks.verify import verify_all

    verdicts, refusals = verify_all(
        submissions or [], board=board, rerun=rerun, strict=strict, logs=logs, workers=workers,
        onnx=onnx,
    )
    for verdict in verdicts:
        print(verdict.line())
        for warning in verdict.warnings:
            print(f"warning: {' '.join(warning.split())}", file=sys.stderr)
    for refusal in refusals:
        print(f"error: {refusal}", file=sys.stderr)
    if refusals:
        raise typer.Exit(2)


def pack(
    submission: Annotated[Path, typer.Argument(help="A submission file.")],
    out: Annotated[Path, typer.Option("--out", help="The pack to write (e.g. <id>.tar.xz).")],
    logs: Annotated[
        Path | None,
        typer.Option(help="Where the logs are, if not where the submission says."),
    ] = None,
) -> None:
    """Write one xz-compressed tar with every file SUBMISSION's hashes name, and a manifest;
    `verify SUBMISSION --logs PACK` checks the submission from it."""
    from benchmarks.packs import PackError, write_pack
    from benchmarks.submission import sha256_file
    from benchmarks.verify import load_submission, logs_root

    data = load_submission(submission)
    root = logs_root(data, submission, logs)
    if root is None:
        raise PackError(f"{submission} records no logs location: give it with --logs")
    report = write_pack(data, sha256_file(submission), root, out)
    print(f"packed {report.files} files ({report.file_bytes:,} bytes, {report.recreated} MCAP "
          f"re-created from columns) into {report.path}: {report.pack_bytes:,} bytes")


def leaderboard(
    board: Annotated[Path, _BOARD_OPTION] = DEFAULT_BOARD,
    recheck: Annotated[
        bool, typer.Option("--recheck", help="Verify every submission, not only new ones.")
    ] = False,
    rerun: Annotated[
        bool, typer.Option("--rerun", help="Also re-execute one seed per entry.")
    ] = False,
    workers: Annotated[int, _RERUN_WORKERS] = 1,
) -> None:
    """Regenerate the board's README.md, index.html, leaderboard.csv and plots from its
    submissions."""
    from benchmarks.leaderboard import regenerate

    result = regenerate(board, recheck=recheck, rerun=rerun, workers=workers)
    console = _console()
    for table in result.rich_tables():
        console.print(table)
    console.print(f"regenerated {board / 'README.md'} ({len(result.trust)} submissions)")


def withdraw(
    submission: Annotated[Path, typer.Argument(help="A submission file of the board.")],
    task: Annotated[str, typer.Option("--task", help="Task id or task folder of the entries.")],
    algorithm: Annotated[
        list[str], typer.Option("--algorithm", help="Algorithm of an entry (repeatable).")
    ],
    reason: Annotated[
        str, typer.Option("--reason", help="Why, e.g. 're-made under numeric regime 1'.")
    ],
    board: Annotated[Path, _BOARD_OPTION] = DEFAULT_BOARD,
) -> None:
    """Take entries out of a published submission (one re-made elsewhere, say), keeping the
    trust level checked for the rest; then run `leaderboard`."""
    from benchmarks.withdraw import withdraw as withdraw_entries

    gone = withdraw_entries(submission, board, task=task, algorithms=algorithm, reason=reason)
    print(f"withdrew {', '.join(gone)} from {submission}; regenerate with learnsees-bench "
          "leaderboard")


def register(app: typer.Typer) -> None:
    """Add the commands of this module to the command line."""
    for command in (report, submit, verify, pack, leaderboard, withdraw):
        app.command()(command)
