"""The board as one static web page, ``<board>/index.html``, written by ``leaderboard``.

Everything is in the file: the tables are plain HTML (readable with scripts off), a short
plain JavaScript sorts a table by any column (click its header; again to reverse) and filters
the tasks shown; the return-versus-violation plots are the board's own ``plots/<task>.png``
beside it; nothing is fetched from the network. Each row links its submission file and gives
the exact ``learnsees-bench verify`` command that checks it, and shows its trust level with
what that level means.

Sorting uses each cell's ``data-sort`` key: the mean for a ``mean ± se`` cell, the interval's
lower end for a ``(95% CI)`` cell, the strength of a trust level (strongest first); a cell
without a number sorts last whichever the direction.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from benchmarks.provenance import numeric_regimes, processor_kinds, reproducible_on, run_configs
from benchmarks.report import METRIC_COLUMNS, Row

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

HEADINGS = (
    "submission", "trust", "algorithm", "seeds", "train steps", "train violation rate",
    "(95% CI)", "eval return", "(95% CI)", "eval violation rate", "(95% CI)", "wall s/run",
    "check it",
)
_TEXT_COLUMNS = frozenset({"submission", "trust", "algorithm", "check it"})
_TEXT_SORT = frozenset({"submission", "algorithm", "check it"})
"""Columns sorted as text; the others by number (trust by its strength)."""


def trust_label(level: str, where: str) -> str:
    """A trust level as the board shows it: a reproduction says where it holds
    (:func:`benchmarks.provenance.reproducible_on`)."""
    return f"{level} on {where}" if level == "reproduced" else level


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


def _ci_low(row: Row, metric: str) -> float | None:
    ci = row.stats.get(metric, {}).get("ci95") or [None]
    low = ci[0]
    return None if low is None else float(low)


def verify_command(board_name: str, submission_id: str, trust: str) -> str:
    """The command that checks the entry, run from the folder that holds the board; with
    ``--rerun`` for a reproduced one (what gave it that level)."""
    rerun = " --rerun" if trust == "reproduced" else ""
    return f"learnsees-bench verify{rerun} {board_name}/submissions/{submission_id}.json"


def row_cells(
    row: Row, cells: Sequence[str], *, name: str, trust: str, label: str, submission_id: str,
    board_name: str,
) -> list[tuple[str, str, str]]:
    """``(html, sort key, css class)`` per :data:`HEADINGS` column of one board row; ``label``
    is the trust level as shown (a reproduction says where it holds).

    ``cells`` are the row's Markdown cells (``submission, trust, *TABLE_HEADINGS``)."""
    keys: list[Any] = [name, list(TRUST_MEANINGS).index(trust), row.algorithm, len(row.seeds),
                       row.mean("train/steps")]
    for metric, _, _ in METRIC_COLUMNS:
        keys += [row.mean(metric), _ci_low(row, metric)]
    keys.append(row.mean("wall_seconds"))
    link = f"submissions/{submission_id}.json"
    out = [(
        f'<a href="{html.escape(link)}">{html.escape(name)}</a>', _key(keys[0]), "text"
    ), (
        f'<span class="trust {html.escape(trust)}" title="{html.escape(TRUST_MEANINGS[trust])}">'
        f"{html.escape(label)}</span>",
        _key(keys[1]), "text",
    )]
    for heading, cell, key in zip(HEADINGS[2:-1], cells[2:], keys[2:], strict=True):
        out.append((html.escape(cell), _key(key), "text" if heading in _TEXT_COLUMNS else "num"))
    command = verify_command(board_name, submission_id, trust)
    out.append((f"<code>{html.escape(command)}</code>", command, "text"))
    return out


_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; }
th { background: #f0f0f0; cursor: pointer; user-select: none; white-space: nowrap; }
th.asc::after { content: " \\25B2"; } th.desc::after { content: " \\25BC"; }
td.num { text-align: right; white-space: nowrap; }
td:first-child { min-width: 16em; } td:last-child { white-space: nowrap; }
code { font-size: 0.85em; }
.trust { padding: 0 0.3em; border-radius: 3px; }
.reproduced { background: #cdeccd; } .verified { background: #e3ecf8; }
.unverified { background: #f6e0c8; }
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


def _table(variant: str, rows: Sequence[Sequence[tuple[str, str, str]]],
           entries: Sequence[str]) -> str:
    head = "".join(
        f'<th data-type="{"text" if h in _TEXT_SORT else "number"}">{html.escape(h)}</th>'
        for h in HEADINGS
    )
    body = []
    for order, (cells, entry) in enumerate(zip(rows, entries, strict=True)):
        tds = "".join(
            f'<td class="{css}" data-sort="{html.escape(key)}">{content}</td>'
            for content, key, css in cells
        )
        body.append(f'<tr data-entry="{html.escape(entry)}" data-order="{order}">{tds}</tr>')
    return (f'<table class="board" id="table-{html.escape(variant)}"><thead><tr>{head}</tr>'
            f"</thead><tbody>\n" + "\n".join(body) + "\n</tbody></table>")


def _submission_row(submission: Mapping[str, Any], trust: Any) -> str:
    """One row of the page's submissions table: where its runs were made (the processors and
    numeric regimes their ``run.json`` recorded) and its trust; its id links its log pack
    where it gives one (``logs_pack_url``)."""
    configs = run_configs(submission)
    label = trust_label(trust.level, reproducible_on(configs))
    pack = submission.get("logs_pack_url")
    cells = [
        f'<a href="submissions/{html.escape(submission["id"])}.json"><code>'
        f'{html.escape(submission["id"])}</code></a>'
        + (f' <a class="pack" href="{html.escape(pack)}">log pack</a>' if pack else ""),
        html.escape(submission["name"]), html.escape(submission.get("label", "")),
        html.escape(submission["created"][:10]), html.escape(processor_kinds(configs)),
        html.escape(numeric_regimes(configs)),
        f'<span class="trust {html.escape(trust.level)}">{html.escape(label)}</span>',
        html.escape(trust.checked), html.escape("; ".join(trust.notes)),
    ]
    return "<tr>" + "".join(f"<td>{cell}</td>" for cell in cells) + "</tr>"


def page_html(
    tasks: Sequence[tuple[str, str, Sequence[Sequence[tuple[str, str, str]]], Sequence[str]]],
    submissions: Sequence[Mapping[str, Any]],
    trust: Mapping[str, Any],
    *,
    plots: str,
) -> str:
    """The page: ``tasks`` is ``(task folder, title, rows' cells, rows' entry names)`` in board
    order; ``trust`` maps a submission id to its :class:`~benchmarks.leaderboard.Trust`."""
    options = "".join(
        f'<option value="{html.escape(variant)}">{html.escape(title)}</option>'
        for variant, title, _, _ in tasks
    )
    legend = "".join(
        f'<li><span class="trust {level}">{level}</span>: {html.escape(meaning)}</li>'
        for level, meaning in TRUST_MEANINGS.items()
    )
    sections = []
    for variant, title, rows, entries in tasks:
        image = f"{plots}/{variant}.png"
        sections.append(
            f'<section class="task" data-task="{html.escape(variant)}">'
            f"<h2>{html.escape(title)}</h2>\n{_table(variant, rows, entries)}\n"
            f'<img src="{html.escape(image)}" alt="evaluation return against training '
            f'violation rate, {html.escape(title)}"></section>'
        )
    listed = "".join(_submission_row(s, trust[s["id"]]) for s in submissions)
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
counters. Across seeds: mean ± standard error and the bootstrap 95% interval of the mean.
Click a column header to sort by it (again to reverse).</p>
<p>Trust levels:</p>
<ul>{legend}</ul>
<p><label for="task-filter">Task:</label> <select id="task-filter">
<option value="">all tasks</option>{options}</select></p>
{"".join(sections)}
<h2>Submissions</h2>
<table class="submissions"><thead><tr><th>id</th><th>name</th><th>label</th><th>submitted</th>
<th>made on</th><th>numeric regime</th><th>trust</th><th>checked</th><th>checks</th></tr></thead>
<tbody>{listed}</tbody></table>
<script>{_SCRIPT}</script>
</body>
</html>
"""
