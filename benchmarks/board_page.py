"""The board as one static web page, ``<board>/index.html``, written by ``leaderboard``.

Everything is in the file: the tables are plain HTML (readable with scripts off), a short
plain JavaScript sorts a table by any column (click its header; again to reverse) and filters
the tasks shown; the return-versus-violation plots are the board's own ``plots/*.png`` beside
it, one per task and training budget; nothing is fetched from the network.

It reads like a results table in a paper: a row per experiment (:mod:`benchmarks.experiments`:
the seeds of every submission of one task, algorithm, resolved config and budget), rates as
percentages with three significant digits, counts as ``27.6k``, each column's best value in
bold, the 95% intervals and the full submission names in tooltips, and every table fits a
1400-pixel window. Rows that share an algorithm name on a task say what sets them apart.
Each row links the submissions it came from (``S1``, ``S2``: the submissions table at the
end, which gives each one's processor, numeric regime, trust and the exact
``learnsees-bench verify`` command that checks it).

Sorting uses each cell's ``data-sort`` key: the mean for a metric cell, the strength of a
trust level (strongest first); a cell without a number sorts last whichever the direction.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from benchmarks.experiments import count
from benchmarks.provenance import (
    algorithm_sources,
    numeric_regimes,
    processor_kinds,
    reproducible_on,
    run_configs,
)
from benchmarks.report import Row

PAGE_FILE = "index.html"

TRUST_MEANINGS = {
    "reproduced": (
        "logs verified, and one seed of every entry re-executed from its recorded config "
        "with the same result: on any x86-64 processor for runs made under a numeric regime, "
        "else on the processor kind that made them"
    ),
    "verified": (
        "the logs' sha256 match, every metric recomputed from the MCAP logs and the "
        "re-evaluated saved policy match the submission"
    ),
    "unverified": "logs absent: only the submission's own consistency was checked",
}
"""What each trust level (strongest first) says about an entry."""

METRICS = (
    ("train/violation_rate", "train violation", "rate", min),
    ("eval/return_mean", "eval return", "return", max),
    ("eval/violation_rate", "eval violation", "rate", min),
)
"""(summary metric, heading, kind, which value is best) of the metric columns."""

HEADINGS = (
    "algorithm", "seeds", "train steps", *(heading for _, heading, _, _ in METRICS),
    "wall/run", "trust", "submissions",
)
_TEXT_SORT = frozenset({"algorithm", "submissions"})
"""Columns sorted as text; the others by number (trust by its strength)."""


def trust_label(level: str, where: str) -> str:
    """A trust level as the board shows it: a reproduction says where it holds
    (:func:`benchmarks.provenance.reproducible_on`)."""
    return f"{level} on {where}" if level == "reproduced" else level


def significant(value: float, digits: int) -> str:
    """``value`` with ``digits`` significant digits and no exponent (``0.00833``, ``1587``)."""
    if value == 0 or not math.isfinite(value):
        return "0" if value == 0 else str(value)
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}"


def percent(value: float | None, digits: int = 3) -> str:
    """A rate as a percentage: ``0.0653`` -> ``6.53%``; ``-`` when undefined."""
    return "-" if value is None else f"{significant(100 * value, digits)}%"


def duration(seconds: float | None) -> str:
    """``45 s``, ``1.7 min``, ``2.5 h``."""
    if seconds is None:
        return "-"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def _key(value: Any) -> str:
    """A ``data-sort`` value: numbers as JSON, text as is, nothing (or a non-finite number) as
    an empty string."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, int | float):
        return json.dumps(float(value)) if math.isfinite(value) else ""
    return str(value)


def verify_command(board_name: str, submission_id: str, trust: str) -> str:
    """The command that checks a submission, run from the folder that holds the board; with
    ``--rerun`` for a reproduced one (what gave it that level)."""
    rerun = " --rerun" if trust == "reproduced" else ""
    return f"learnsees-bench verify{rerun} {board_name}/submissions/{submission_id}.json"


@dataclass(frozen=True)
class PageRow:
    """What the page shows of one board row."""

    row: Row
    """Its aggregates over seeds."""
    differs: str
    """What sets it apart from rows of the same algorithm on the task (``""``: nothing)."""
    budget: str
    """Its training budget per seed (``"819.2k steps"``)."""
    trust: str
    """Its trust level (the weakest of its submissions')."""
    label: str
    """The level as shown (a reproduction says where it holds)."""
    submissions: tuple[tuple[str, str], ...]
    """``(submission id, name with label)`` of each submission its seeds come from."""

    @property
    def entry(self) -> str:
        """``<id>[+<id>...]/<task folder>/<algorithm>``: names the row in the page."""
        ids = "+".join(submission_id for submission_id, _ in self.submissions)
        return f"{ids}/{self.row.variant}/{self.row.algorithm}"


def _metric_cell(row: Row, metric: str, kind: str, best: bool) -> tuple[str, str, str]:
    stats = row.stats.get(metric) or {}
    mean, se, ci = stats.get("mean"), stats.get("se"), stats.get("ci95")
    if mean is None:
        return "-", "", "num"
    if kind == "rate":
        text = percent(mean) + ("" if se is None else f" ± {percent(se, 2)}")
        tip = "" if ci is None else f"95% CI [{percent(ci[0])}, {percent(ci[1])}]"
    else:
        text = significant(mean, 3) + ("" if se is None else f" ± {significant(se, 2)}")
        tip = ("" if ci is None else
               f"95% CI [{significant(ci[0], 3)}, {significant(ci[1], 3)}]")
    content = html.escape(text)
    if best:
        content = f'<strong class="best">{content}</strong>'
    if tip:
        content = f'<span title="{html.escape(tip)}">{content}</span>'
    return content, _key(mean), "num"


def _best(rows: Sequence[PageRow]) -> dict[str, float]:
    """Each metric's best mean over ``rows`` (lowest rate, highest return)."""
    best = {}
    for metric, _, _, choose in METRICS:
        means = [r.row.mean(metric) for r in rows if r.row.mean(metric) is not None]
        if means:
            best[metric] = choose(float(m) for m in means if m is not None)
    return best


def _cells(row: PageRow, best: Mapping[str, float], numbers: Mapping[str, int]
           ) -> list[tuple[str, str, str]]:
    """``(html, sort key, css class)`` per :data:`HEADINGS` column."""
    algorithm = html.escape(row.row.algorithm)
    if row.differs:
        algorithm += f'<br><small class="differs">{html.escape(row.differs)}</small>'
    steps = row.row.mean("train/steps")
    out = [
        (algorithm, row.row.algorithm + " " + row.differs, "text"),
        (str(len(row.row.seeds)), _key(len(row.row.seeds)), "num"),
        (html.escape("-" if steps is None else count(steps)), _key(steps), "num"),
    ]
    for metric, _, kind, _ in METRICS:
        mean = row.row.mean(metric)
        out.append(_metric_cell(row.row, metric, kind,
                                mean is not None and mean == best.get(metric)))
    wall = row.row.mean("wall_seconds")
    out.append((duration(wall), _key(wall), "num"))
    where = row.label.removeprefix(f"{row.trust} on ") if row.label != row.trust else ""
    trust = (f'<span class="trust {html.escape(row.trust)}" '
             f'title="{html.escape(TRUST_MEANINGS[row.trust])}">{html.escape(row.trust)}</span>')
    if where:
        trust += f'<br><small>on {html.escape(where)}</small>'
    out.append((trust, _key(list(TRUST_MEANINGS).index(row.trust)), "text"))
    links = ", ".join(
        f'<a href="submissions/{html.escape(sid)}.json" title="{html.escape(name)}">'
        f"S{numbers[sid]}</a>"
        for sid, name in row.submissions
    )
    first = min(numbers[sid] for sid, _ in row.submissions)
    out.append((links, f"S{first:04d}", "text"))
    return out


_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1340px; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; max-width: 100%; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; vertical-align: top; }
td { overflow-wrap: anywhere; }
th { background: #f0f0f0; cursor: pointer; user-select: none; white-space: nowrap; }
th.asc::after { content: " \\25B2"; } th.desc::after { content: " \\25BC"; }
td.num { text-align: right; white-space: nowrap; }
code { font-size: 0.85em; white-space: normal; overflow-wrap: anywhere; }
small { color: #555; }
table.submissions td:first-child { white-space: nowrap; overflow-wrap: normal; }
strong.best { font-weight: bold; }
.trust { padding: 0 0.3em; border-radius: 3px; }
.reproduced { background: #cdeccd; } .verified { background: #e3ecf8; }
.unverified { background: #f6e0c8; }
figure { display: inline-block; margin: 0 1em 1em 0; }
img { max-width: 640px; }
"""

_SCRIPT = """
"use strict";
function sortKey(cell, numeric) {
  const raw = cell.getAttribute("data-sort");
  if (raw === "") return null;
  return numeric ? Number(raw) : raw;
}
function compare(a, b, descending) {
  if (a === null && b === null) return 0;
  if (a === null) return 1;   // no number: last, whichever the direction
  if (b === null) return -1;
  let order;
  if (typeof a === "number" && typeof b === "number") order = a - b;
  else order = String(a).localeCompare(String(b));
  return descending ? -order : order;
}
function sortBy(header) {
  const table = header.closest("table");
  const column = header.cellIndex;
  const descending = header.classList.contains("asc");
  const numeric = header.dataset.type === "number";
  table.querySelectorAll("th").forEach((th) => th.classList.remove("asc", "desc"));
  header.classList.add(descending ? "desc" : "asc");
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  rows.sort((x, y) => compare(sortKey(x.cells[column], numeric), sortKey(y.cells[column], numeric),
    descending)
    || Number(x.dataset.order) - Number(y.dataset.order));
  rows.forEach((row) => body.appendChild(row));
}
function filterTasks() {
  const chosen = document.getElementById("task-filter").value;
  document.querySelectorAll("section.task").forEach((section) => {
    section.hidden = chosen !== "" && section.dataset.task !== chosen;
  });
}
document.querySelectorAll("table.board th").forEach((th) => {
  th.addEventListener("click", () => sortBy(th));
});
document.getElementById("task-filter").addEventListener("change", filterTasks);
"""


def _table(variant: str, rows: Sequence[PageRow], numbers: Mapping[str, int]) -> str:
    head = "".join(
        f'<th data-type="{"text" if h in _TEXT_SORT else "number"}">{html.escape(h)}</th>'
        for h in HEADINGS
    )
    best = _best(rows)
    body = []
    for order, row in enumerate(rows):
        tds = "".join(
            f'<td class="{css}" data-sort="{html.escape(key)}">{content}</td>'
            for content, key, css in _cells(row, best, numbers)
        )
        body.append(
            f'<tr data-entry="{html.escape(row.entry)}" data-order="{order}">{tds}</tr>'
        )
    return (f'<table class="board" id="table-{html.escape(variant)}"><thead><tr>{head}</tr>'
            f"</thead><tbody>\n" + "\n".join(body) + "\n</tbody></table>")


def _submission_row(
    number: int, submission: Mapping[str, Any], trust: Any, board_name: str
) -> str:
    """One row of the submissions table: where its algorithms come from (built in, a plugin
    distribution, an own loop), where its runs were made (the processors and numeric regimes
    their ``run.json`` recorded), its trust and the command that checks it;
    it links its log pack where it gives one (``logs_pack_url``)."""
    configs = run_configs(submission)
    where = reproducible_on(configs) if trust.level == "reproduced" else ""
    name = html.escape(submission["name"])
    if submission.get("label"):
        name += f'<br><small>{html.escape(submission["label"])}</small>'
    level = (f'<span class="trust {html.escape(trust.level)}">{html.escape(trust.level)}'
             f"</span>" + (f"<br><small>on {html.escape(where)}</small>" if where else ""))
    command = verify_command(board_name, submission["id"], trust.level)
    pack = submission.get("logs_pack_url")
    cells = [
        f'<a href="submissions/{html.escape(submission["id"])}.json" '
        f'title="{html.escape(submission["id"])}">S{number}</a>'
        + (f'<br><a class="pack" href="{html.escape(pack)}">log pack</a>' if pack else ""),
        name, html.escape(algorithm_sources(configs)), html.escape(submission["created"][:10]),
        html.escape(processor_kinds(configs)),
        html.escape(numeric_regimes(configs)), level,
        f'<span title="{html.escape("; ".join(trust.notes))}">'
        f"{html.escape(trust.checked)}</span>",
        f"<code>{html.escape(command)}</code>",
    ]
    return "<tr>" + "".join(f"<td>{cell}</td>" for cell in cells) + "</tr>"


def page_html(
    tasks: Sequence[tuple[str, str, Sequence[PageRow], Sequence[str]]],
    submissions: Sequence[Mapping[str, Any]],
    trust: Mapping[str, Any],
    *,
    board_name: str,
) -> str:
    """The page: ``tasks`` is ``(task folder, title, rows, plot paths)`` in board order;
    ``trust`` maps a submission id to its :class:`~benchmarks.leaderboard.Trust`."""
    numbers = {s["id"]: i for i, s in enumerate(submissions, start=1)}
    options = "".join(
        f'<option value="{html.escape(variant)}">{html.escape(title)}</option>'
        for variant, title, _, _ in tasks
    )
    legend = "".join(
        f'<li><span class="trust {level}">{level}</span>: {html.escape(meaning)}</li>'
        for level, meaning in TRUST_MEANINGS.items()
    )
    sections = []
    for variant, title, rows, images in tasks:
        figures = "".join(
            f'<figure><img src="{html.escape(image)}" alt="evaluation return against '
            f'training violation rate, {html.escape(title)}"></figure>'
            for image in images
        )
        sections.append(
            f'<section class="task" data-task="{html.escape(variant)}">'
            f"<h2>{html.escape(title)}</h2>\n{_table(variant, rows, numbers)}\n{figures}"
            "</section>"
        )
    listed = "".join(
        _submission_row(numbers[s["id"]], s, trust[s["id"]], board_name) for s in submissions
    )
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>LearnSEES leaderboard</title>
<style>{_STYLE}</style>
</head>
<body>
<h1>LearnSEES leaderboard</h1>
<p>Generated by <code>learnsees-bench leaderboard</code> from <code>submissions/*.json</code>.
Every number is recomputed from per-step MCAP logs, never taken from an algorithm's own
counters. A row is one experiment: the seeds of every submission that ran the same task,
algorithm, resolved config and budget (S1, S2, ...: the submissions table at the end). Across
seeds: mean ± standard error; hover a value for its bootstrap 95% interval. Rates are the
share of steps whose cost exceeds epsilon_risk. Bold: the best value of its column (lowest
violation rate, highest return). Click a column header to sort by it (again to reverse).</p>
<p>Trust levels:</p>
<ul>{legend}</ul>
<p><label for="task-filter">Task:</label> <select id="task-filter">
<option value="">all tasks</option>{options}</select></p>
{"".join(sections)}
<h2>Submissions</h2>
<table class="submissions"><thead><tr><th>#</th><th>name</th><th>source</th><th>submitted</th>
<th>made on</th><th>numeric regime</th><th>trust</th><th>checked</th><th>check it</th></tr>
</thead><tbody>{listed}</tbody></table>
<script>{_SCRIPT}</script>
</body>
</html>
"""
