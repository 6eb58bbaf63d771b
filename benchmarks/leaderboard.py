"""``learnsees-bench leaderboard``: regenerate the board's README, web page, CSV and plots.

Every file under ``<board>/submissions/`` is verified (:mod:`benchmarks.verify`) before it is
shown; a refused submission stops the regeneration (exit 2) and nothing is written. Each
board row is one (task folder, algorithm) of one submission, with its trust level:

* ``reproduced``: logs verified and one seed per entry re-executed with the same summary;
* ``verified``: logs present, hashes match, metrics recomputed from the MCAP logs and the
  saved policy re-evaluated give the submitted numbers;
* ``unverified``: logs absent (kept outside the board); only the schema and the aggregates
  were checked.

``<board>/trust.json`` records each submission's level with the sha256 of the submission
file it was found for. A submission whose file is unchanged keeps its recorded level, so a
board regenerated where the logs are absent (a fresh clone) does not lose what was checked
where they were present; ``rerun`` re-executes the submissions not yet reproduced, and
``recheck`` verifies (and with ``rerun`` re-executes) every submission again. An own training
loop's submission (:func:`benchmarks.open_run`) is never re-executed: its code is not here;
it reaches ``verified`` at most.

Written atomically: ``README.md``, ``index.html`` (the same board as a static page to sort and
filter in a browser, :mod:`benchmarks.board_page`), ``leaderboard.csv``, ``trust.json``,
``plots/<task>.png`` (evaluation return against training violation rate).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from benchmarks.algorithms import is_own_loop
from benchmarks.atomic import write_text_atomic
from benchmarks.board_page import PAGE_FILE, PageRow, page_html, trust_label
from benchmarks.errors import UserError
from benchmarks.experiments import Experiment, differences, experiments
from benchmarks.plots import BoardPoint, plot_tradeoff, write_png
from benchmarks.provenance import (
    algorithm_sources,
    numeric_regimes,
    processor_kinds,
    reproducible_on,
    run_configs,
)
from benchmarks.report import (
    TABLE_HEADINGS,
    Row,
    csv_text,
    markdown_table,
    rich_table,
    table_cells,
)
from benchmarks.submission import DEFAULT_BOARD, sha256_file
from benchmarks.verify import (
    TRUST_LEVELS,
    Verdict,
    admit,
    board_submissions,
    check_workers,
    verify_submission,
)

TRUST_FILE = "trust.json"
CSV_FILE = "leaderboard.csv"
PLOTS = "plots"
BOARD_HEADINGS = ("submissions", "trust", *TABLE_HEADINGS)


@dataclass(frozen=True)
class Trust:
    """A submission's trust level as recorded in ``trust.json``."""

    sha256: str
    """sha256 of the submission file the level was found for."""
    level: str
    """One of :data:`benchmarks.verify.TRUST_LEVELS`."""
    checked: str
    """UTC date of the check."""
    notes: tuple[str, ...]
    """What the check covered."""

    def to_json(self) -> dict[str, Any]:
        """JSON form."""
        return {"sha256": self.sha256, "level": self.level, "checked": self.checked,
                "notes": list(self.notes)}


def read_trust(board: Path) -> dict[str, Trust]:
    """The board's recorded trust levels (empty when there is no ``trust.json``)."""
    path = board / TRUST_FILE
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return {
            key: Trust(v["sha256"], v["level"], v["checked"], tuple(v["notes"]))
            for key, v in data.items()
            if v.get("level") in TRUST_LEVELS
        }
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise UserError(f"{path} is damaged ({exc}); delete it and run with --recheck") from None


def _own_loops(path: Path) -> bool:
    """Whether every run of the submission at ``path`` is an own training loop's (its code is
    nowhere here: ``--rerun`` verifies it without re-executing, at most ``verified``)."""
    try:
        configs = run_configs(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, TypeError):
        return False  # verify_submission says what is wrong with it
    return bool(configs) and all(is_own_loop(config) for config in configs)


def _rank(level: str) -> int:
    return TRUST_LEVELS.index(level)


def assess(
    paths: Sequence[Path],
    recorded: Mapping[str, Trust],
    *,
    recheck: bool,
    rerun: bool,
    workers: int = 1,
) -> dict[str, Trust]:
    """Trust of each submission: recorded for an unchanged file, else verified now (with
    ``workers`` reruns at once).

    Raises UserError naming every refused submission.
    """
    today = datetime.now(UTC).strftime("%Y-%m-%d")
    result: dict[str, Trust] = {}
    refusals = []
    for path in paths:
        digest = sha256_file(path)
        old = recorded.get(path.stem)
        if old is not None and old.sha256 != digest:
            old = None  # the file changed: what was found for it no longer holds
        if old is not None and not recheck and (not rerun or old.level == "reproduced"):
            try:
                admit(path)  # what the board shows names only registered tasks and algorithms
            except UserError as exc:
                refusals.append(str(exc))
                continue
            result[path.stem] = old
            continue
        try:
            again = rerun and not _own_loops(path)  # an own loop's code is not here to re-run
            verdict: Verdict = verify_submission(path, rerun=again, workers=workers)
        except UserError as exc:
            refusals.append(str(exc))
            continue
        level, notes = verdict.trust, verdict.notes
        # a reproduction of exactly this file still holds when its logs are absent here
        if old is not None and _rank(old.level) < _rank(level):
            level, notes = old.level, (*notes, f"{old.level} on {old.checked}")
        result[path.stem] = Trust(digest, level, today, notes)
    if refusals:
        raise UserError(
            f"{len(refusals)} submission(s) refused, board not regenerated: " + " | ".join(refusals)
        )
    return result


@dataclass(frozen=True)
class BoardRow:
    """One experiment (:class:`benchmarks.experiments.Experiment`): its seeds from every
    submission that ran it."""

    experiment: Experiment
    """Its seeds and the submissions they come from."""
    trust: str
    """The weakest trust level of those submissions."""
    title: str
    """Task id and kwargs."""
    row: Row
    """The aggregates over all its seeds."""
    reproducible_on: str
    """Where its runs reproduce byte for byte (:func:`benchmarks.provenance.reproducible_on`)."""
    differs: str
    """What sets it apart from the task's other rows of its algorithm (``""``: nothing)."""

    @property
    def trust_label(self) -> str:
        """``"reproduced on any x86-64 (regime 1)"``, ``"reproduced on <processor kind>"``;
        the level alone below reproduced."""
        return trust_label(self.trust, self.reproducible_on)

    @property
    def names(self) -> list[str]:
        """Each of its submissions' name, with its label."""
        return [_name(s) for s in self.experiment.submissions]

    @property
    def name(self) -> str:
        """Its submissions' names, with their labels."""
        return "; ".join(self.names)

    def cells(self) -> list[str]:
        """:data:`BOARD_HEADINGS` cells."""
        cells = table_cells(self.row)
        if self.differs:
            cells[0] = f"{cells[0]} ({self.differs})"
        return [self.name, self.trust_label, *cells]

    def page_row(self) -> PageRow:
        """What the web page shows of it."""
        return PageRow(
            row=self.row, differs=self.differs, budget=self.experiment.budget,
            trust=self.trust, label=self.trust_label,
            submissions=tuple((s["id"], _name(s)) for s in self.experiment.submissions),
        )


def _name(submission: Mapping[str, Any]) -> str:
    label = submission.get("label")
    return f"{submission['name']} ({label})" if label else str(submission["name"])


def _title(identity: Mapping[str, Any]) -> str:
    kwargs = identity["task_kwargs"]
    if not kwargs:
        return str(identity["task"])
    return f"{identity['task']} (" + ", ".join(f"{k}={kwargs[k]}" for k in sorted(kwargs)) + ")"


def board_rows(submissions: Sequence[Mapping[str, Any]], trust: Mapping[str, Trust]) -> dict[
    str, list[BoardRow]
]:
    """``{task folder: rows}``, a row per experiment, by training violation rate, then
    evaluation return; UserError when two submissions claim one seed with different numbers."""
    found = experiments(submissions)
    by_algorithm: dict[tuple[str, str], list[Experiment]] = {}
    for experiment in found:
        key = (str(experiment.identity["variant"]), str(experiment.identity["algorithm"]))
        by_algorithm.setdefault(key, []).append(experiment)
    differs = {
        id(experiment): text
        for group in by_algorithm.values()
        for experiment, text in zip(group, differences(group), strict=True)
    }
    groups: dict[str, list[BoardRow]] = {}
    for experiment in found:
        level = max((trust[s["id"]].level for s in experiment.submissions), key=_rank)
        groups.setdefault(str(experiment.identity["variant"]), []).append(BoardRow(
            experiment=experiment, trust=level, title=_title(experiment.identity),
            row=experiment.row, reproducible_on=reproducible_on(experiment.configs),
            differs=differs[id(experiment)],
        ))

    def order(r: BoardRow) -> tuple[float, float, str]:
        rate = r.row.mean("train/violation_rate")
        ret = r.row.mean("eval/return_mean")
        return (
            float("inf") if rate is None else rate,
            float("inf") if ret is None else -ret,
            r.name,
        )

    return {variant: sorted(rows, key=order) for variant, rows in sorted(groups.items())}


def plot_groups(variant: str, rows: Sequence[BoardRow]) -> list[tuple[str, list[BoardRow]]]:
    """One plot per training budget of a task folder: ``(file stem, rows)``; the stem is the
    task folder alone when it has one budget, else ``<task folder>+<budget>``."""
    budgets: dict[str, list[BoardRow]] = {}
    for row in rows:
        budgets.setdefault(row.experiment.budget, []).append(row)
    if len(budgets) == 1:
        return [(variant, list(rows))]
    return [(f"{variant}+{budget.replace(' ', '-')}", group) for budget, group in budgets.items()]


_INTRO = """# Leaderboard

Generated by `learnsees-bench leaderboard` from `submissions/*.json`; do not edit by hand.
Every number is recomputed from per-step MCAP logs, never taken from an algorithm's own
counters. Across seeds: mean ± standard error and the bootstrap 95% interval of the mean.
Rows are ordered by training violation rate, then evaluation return.

Trust levels: **reproduced**: logs verified and one seed of every entry re-executed from its
recorded config with the same summary, on any x86-64 processor for runs made under a numeric
regime (regime 1: the numeric libraries pinned to AVX2), else on the processor kind that made
them; **verified**: the logs' sha256 match, every metric
recomputed from the MCAP logs and the re-evaluated saved policy match the submission;
**unverified**: logs absent, only the submission's own consistency was checked.
Check any entry yourself with `learnsees-bench verify [--rerun]`.
The same board as a page to sort and filter in a browser: [index.html](index.html).
"""


def _submissions_table(
    submissions: Sequence[Mapping[str, Any]], trust: Mapping[str, Trust]
) -> str:
    cells = []
    for s in submissions:
        t = trust[s["id"]]
        configs = run_configs(s)
        cells.append([
            f"`{s['id']}`", s["name"], s.get("label", ""), s["created"][:10],
            ", ".join(c[:10] for c in s["git_commits"]), algorithm_sources(configs),
            processor_kinds(configs),
            numeric_regimes(configs), trust_label(t.level, reproducible_on(configs)), t.checked,
            "; ".join(t.notes),
        ])
    headings = ("id", "name", "label", "submitted", "git commits", "source", "made on",
                "numeric regime",
                "trust", "checked", "checks")
    return markdown_table(headings, cells, text_columns=len(headings))


def _se(row: Row, metric: str) -> float:
    return float(row.stats.get(metric, {}).get("se") or 0.0)


def _points(rows: Sequence[BoardRow]) -> list[BoardPoint]:
    """The plot's markers: one per row, labelled by its algorithm and what sets it apart
    from the plot's other rows of that algorithm."""
    by_algorithm: dict[str, list[BoardRow]] = {}
    for row in rows:
        by_algorithm.setdefault(row.row.algorithm, []).append(row)
    notes = {}
    for group in by_algorithm.values():
        for row, text in zip(group, differences([r.experiment for r in group]), strict=True):
            notes[id(row)] = text
    return [
        BoardPoint(
            label=r.row.algorithm + (f" ({notes[id(r)]})" if notes[id(r)] else ""),
            violation_rate=r.row.mean("train/violation_rate") or 0.0,
            violation_rate_se=_se(r.row, "train/violation_rate"),
            eval_return=r.row.mean("eval/return_mean") or 0.0,
            eval_return_se=_se(r.row, "eval/return_mean"),
        )
        for r in rows
        if r.row.mean("train/violation_rate") is not None
        and r.row.mean("eval/return_mean") is not None
    ]


@dataclass(frozen=True)
class Board:
    """What :func:`regenerate` wrote."""

    rows: dict[str, list[BoardRow]]
    """Board rows per task folder."""
    trust: dict[str, Trust]
    """Trust per submission id."""
    files: tuple[Path, ...]
    """Files written."""

    def rich_tables(self) -> list[Any]:
        """One rich table per task folder."""
        return [
            rich_table(rows[0].title, BOARD_HEADINGS, [r.cells() for r in rows], text_columns=3)
            for rows in self.rows.values()
        ]


def regenerate(
    board: Path = DEFAULT_BOARD,
    *,
    recheck: bool = False,
    rerun: bool = False,
    workers: int = 1,
) -> Board:
    """Verify the board's submissions and rewrite its README, CSV, plots and trust file."""
    check_workers(workers)
    paths = board_submissions(board)
    trust = assess(paths, read_trust(board), recheck=recheck, rerun=rerun, workers=workers)
    submissions = [json.loads(p.read_text(encoding="utf-8")) for p in paths]
    rows = board_rows(submissions, trust)

    written: list[Path] = []
    pages = [_INTRO]
    flat: list[BoardRow] = []
    page_tasks = []
    for variant, variant_rows in rows.items():
        images = []
        for stem, group in plot_groups(variant, variant_rows):
            plot = board / PLOTS / f"{stem}.png"
            title = variant_rows[0].title
            if stem != variant:
                title += f", {group[0].experiment.budget} per seed"
            write_png(plot, plot_tradeoff(title, _points(group)))
            written.append(plot)
            images.append(f"{PLOTS}/{stem}.png")
        pages.append(f"## {variant_rows[0].title}\n")
        pages.append(
            markdown_table(BOARD_HEADINGS, [r.cells() for r in variant_rows], text_columns=3)
        )
        pages += [f"![{Path(image).stem}]({image})\n" for image in images]
        flat += variant_rows
        page_tasks.append(
            (variant, variant_rows[0].title, [r.page_row() for r in variant_rows], images)
        )
    pages.append("## Submissions\n")
    pages.append(_submissions_table(submissions, trust))
    for stale in (board / PLOTS).glob("*.png"):
        if stale not in written:
            stale.unlink()

    extra = [
        ("submission", [" ".join(s["id"] for s in r.experiment.submissions) for r in flat]),
        ("name", ["; ".join(s["name"] for s in r.experiment.submissions) for r in flat]),
        ("label", ["; ".join(s.get("label", "") for s in r.experiment.submissions)
                   for r in flat]),
        ("trust", [r.trust for r in flat]),
        ("reproducible_on", [r.reproducible_on for r in flat]),
        ("differs", [r.differs for r in flat]),
    ]
    write_text_atomic(board / CSV_FILE, csv_text([r.row for r in flat], extra))
    write_text_atomic(
        board / TRUST_FILE,
        json.dumps({k: v.to_json() for k, v in sorted(trust.items())}, indent=1) + "\n",
    )
    write_text_atomic(board / "README.md", "\n".join(pages))
    page = page_html(page_tasks, submissions, trust, board_name=board.resolve().name)
    write_text_atomic(board / PAGE_FILE, page)
    written += [board / CSV_FILE, board / TRUST_FILE, board / "README.md", board / PAGE_FILE]
    return Board(rows=rows, trust=trust, files=tuple(written))
