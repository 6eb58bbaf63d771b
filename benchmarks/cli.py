"""The ``learnsees-bench`` command line.

Bad input of any kind (a malformed suite, an unknown key, task or algorithm, a non-positive
budget or seed count, a missing or truncated MCAP, a bad option) prints one line
``error: ...`` to stderr and exits with status 2, before anything is written.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table
from typer.core import TyperGroup

from benchmarks.cli_reports import register as register_report_commands
from benchmarks.errors import UserError

try:  # recent typer ships its own copy of click, whose exceptions are not click's
    from typer._click.exceptions import ClickException
except ImportError:  # pragma: no cover - typer that uses click itself
    from click import ClickException  # type: ignore[assignment]

USER_ERROR_EXIT = 2
OPTIONAL_STACK = ("safety_gymnasium", "omnisafe")
"""Packages ``pip install .`` cannot bring (envs.compat.INSTALL_HINT): one line if absent."""


class _OneLineErrors(TyperGroup):
    """Turn usage errors and UserErrors into one ``error: ...`` line and exit status 2."""

    def main(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        try:
            result = super().main(
                args=args,
                prog_name=prog_name,
                complete_var=complete_var,
                standalone_mode=False,
                **extra,
            )
        except UserError as exc:
            _fail(str(exc))
        except ModuleNotFoundError as exc:
            if exc.name not in OPTIONAL_STACK:
                raise
            _fail(str(exc))
        except ClickException as exc:
            _fail(exc.format_message(), exc.exit_code or USER_ERROR_EXIT)
        except typer.Abort:
            sys.exit(1)
        if not standalone_mode:
            return result
        sys.exit(result if isinstance(result, int) else 0)


def _fail(message: str, code: int = USER_ERROR_EXIT) -> None:
    line = " ".join(message.split())
    print(f"error: {line}", file=sys.stderr)
    sys.exit(code)


app = typer.Typer(
    cls=_OneLineErrors,
    name="learnsees-bench",
    help="Safe-RL benchmark suite: run suites with every step recorded to MCAP, inspect logs.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.command(
    help=(
        "Run every (task, algorithm, seed) of SUITE; print a table per task when done.\n\n"
        "Each run folder <out>/<task>/<algorithm>/seed-<k>/ gets run.json, steps.mcap (every "
        "training and evaluation step), the final policy checkpoint and, last, summary.json. "
        "The whole suite is checked before anything is written. --task, --algorithm and --seed "
        "run a part of the suite into the same folders (e.g. the paper suite without its long "
        "PointGoal1 group)."
    )
)
def run(
    suite: Annotated[
        Path, typer.Argument(help="Suite file (TOML), e.g. benchmarks/suites/smoke.toml.")
    ],
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output folder of the runs (default: runs/<suite name>)."),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(help="Runs at a time, one process each (default: min(2, CPUs))."),
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume",
            help=(
                "Skip finished runs (those with summary.json; refused if the suite changed "
                "them); continue unfinished ones from their last training-state checkpoint "
                "(to the bytes of a run never interrupted; refused if its config or code "
                "differ), or rerun those without one."
            ),
        ),
    ] = False,
    executor_name: Annotated[
        str,
        typer.Option(
            "--executor", help="local: a process pool here; ray: each run a Ray task."
        ),
    ] = "local",
    address: Annotated[
        str | None,
        typer.Option(help="Ray cluster address for --executor ray (default: a local instance)."),
    ] = None,
    task: Annotated[
        list[str] | None,
        typer.Option(
            "--task",
            help="Run only this task's runs (id or name without 'learnsees/'; repeatable).",
        ),
    ] = None,
    algorithm: Annotated[
        list[str] | None,
        typer.Option("--algorithm", help="Run only this algorithm's runs (repeatable)."),
    ] = None,
    seed: Annotated[
        list[int] | None,
        typer.Option("--seed", help="Run only this seed's runs (repeatable)."),
    ] = None,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help=(
                "Check the suite and list its runs in --out as finished, unfinished (with the "
                "training step --resume continues each from) or to run; run nothing, write "
                "nothing."
            ),
        ),
    ] = False,
) -> None:
    """Run a suite file (see the command's help)."""
    from benchmarks.cli_reports import make_executor
    from benchmarks.runner import collect_summaries, plan_table, prepare, results_tables, run_suite
    from benchmarks.suite import load_suite

    out_dir = out if out is not None else Path("runs") / _safe_name(load_suite(suite).name)
    if dry_run:
        _, todo, finished = prepare(
            suite, out_dir, resume=True, tasks=task or (), algorithms=algorithm or (),
            seeds=seed or (),
        )
        _console().print(plan_table(todo, finished, out_dir))
        return
    executor = make_executor(executor_name, workers, address)
    console = _console()
    result = run_suite(
        suite,
        out_dir,
        executor=executor,
        resume=resume,
        tasks=task or (),
        algorithms=algorithm or (),
        seeds=seed or (),
    )
    specs = [*result.skipped, *(outcome.spec for outcome in result.outcomes)]
    for table in results_tables(collect_summaries(specs, out_dir)):
        console.print(table)
    done = len(result.outcomes) - len(result.failed)
    console.print(
        f"{done} run(s) finished, {len(result.skipped)} already finished, "
        f"{len(result.failed)} failed; results in {out_dir}"
    )
    if result.failed:
        for outcome in result.failed:
            print(f"error: {outcome.spec.relative_dir}: {outcome.error}", file=sys.stderr)
        raise typer.Exit(1)


def _console() -> Console:
    """Standard output; when it is not a terminal (a file, a pipe), wide enough for tables."""
    console = Console()
    return console if console.is_terminal else Console(width=160)


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)


@app.command()
def inspect(
    file: Annotated[Path, typer.Argument(help="A run's steps.mcap.")],
) -> None:
    """Topics, message counts, metadata and the metrics of one MCAP run log.

    A killed run's log (no summary section) shows what is readable: the messages up to its
    last whole chunk and the metrics of its complete episodes, marked truncated (exit 0).
    """
    from benchmarks.metrics import read_statistics, summarize

    console = _console()
    try:
        counts, metadata = read_statistics(file)
        partial = None
    except UserError:
        partial = _partial_or_raise(file)
        counts, metadata = partial.counts, partial.metadata
    console.print(f"[bold]{file}[/bold]", highlight=False, soft_wrap=True)
    if partial is not None:
        episodes = ", ".join(f"{n} {phase}" for phase, n in partial.complete_episodes.items())
        console.print(
            f"truncated: no summary section (a run killed before it finished); read up to its "
            f"last whole chunk ({partial.chunks} chunks); metrics of the complete episodes "
            f"({episodes})",
            highlight=False, soft_wrap=True,
        )
    topics = Table(title="topics", title_justify="left")
    topics.add_column("topic")
    topics.add_column("messages", justify="right")
    for topic, count in sorted(counts.items()):
        topics.add_row(topic, str(count))
    console.print(topics)
    if metadata:
        info = Table(title="metadata", title_justify="left")
        info.add_column("key")
        info.add_column("value")
        for key, value in sorted(metadata.items()):
            info.add_row(key, value)
        console.print(info)
    if "epsilon_risk" not in metadata:
        raise UserError(f"{file}: no epsilon_risk in the MCAP metadata (not a run log?)")
    epsilon_risk = float(metadata["epsilon_risk"])
    metrics = summarize(file) if partial is None else partial.metrics(epsilon_risk)
    title = f"metrics (epsilon_risk = {metadata['epsilon_risk']})"
    table = Table(title=title, title_justify="left")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in metrics.items():
        table.add_row(name, "-" if value is None else f"{value:.6g}")
    console.print(table)


def _partial_or_raise(file: Path) -> Any:
    """The readable part of a truncated log; re-raises the summary reader's error for a file
    that is not one (missing, not MCAP, unreadable from its first record)."""
    from mcap.writer import MCAP0_MAGIC

    from benchmarks.metrics import read_statistics
    from benchmarks.partial_log import read_partial

    try:
        with file.open("rb") as stream:
            is_mcap = stream.read(len(MCAP0_MAGIC)) == MCAP0_MAGIC
    except OSError:
        is_mcap = False
    if not is_mcap:
        read_statistics(file)  # raises its own one-line error
    return read_partial(file)


@app.command()
def tasks() -> None:
    """The registered tasks: spaces, horizon T, epsilon_risk, paper section."""
    import envs

    rows = envs.task_rows()
    table = Table(title="learnsees tasks", title_justify="left")
    columns = list(rows[0]) if rows else []
    headers = {"id": "task", "horizon": "T", "observation_space": "observation",
               "action_space": "action", "paper_section": "paper"}
    for column in columns:
        table.add_column(headers.get(column, column), no_wrap=column in ("id", "epsilon_risk"))
    for row in rows:
        table.add_row(*(str(row[column]) for column in columns))
    _console().print(table)


@app.command()
def algorithms(
    details: Annotated[
        bool,
        typer.Option(
            "--details",
            help="Also load each plugin (imports its module) to list its presets.",
        ),
    ] = False,
) -> None:
    """The registered algorithms, where each comes from (built in, or a plugin's distribution
    and version) and their presets (<algorithm>@<preset> in a suite).

    Plugins are read from their distributions' metadata (the entry-point group
    learnsees_bench.algorithms); their modules are imported only with --details.
    """
    from benchmarks.algorithms import ALGORITHMS, get_algorithm, plugins

    installed = plugins()
    table = Table(title="learnsees-bench algorithms", title_justify="left")
    table.add_column("name", no_wrap=True)
    table.add_column("source")
    table.add_column("presets")
    for name in ALGORITHMS:
        entry = get_algorithm(name)
        presets = "; ".join(f"{name}@{p}: {pr.summary}" for p, pr in entry.presets.items())
        table.add_row(name, "built in", presets or "-")
    table.add_row("omnisafe:<Algo>", "built in",
                  "- (any OmniSafe algorithm: omnisafe:CPO, omnisafe:PPOLag)")
    for name, ref in installed.items():
        if details:
            entry = get_algorithm(name)
            presets = "; ".join(f"{name}@{p}: {pr.summary}" for p, pr in entry.presets.items())
        else:
            presets = "(not loaded: --details)"
        table.add_row(name, f"plugin {ref.distribution} {ref.version} ({ref.value})",
                      presets or "-")
    _console().print(table)


register_report_commands(app)


if __name__ == "__main__":
    app()
