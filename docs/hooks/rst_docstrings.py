"""Griffe extension of the documentation site: the suite's reST docstrings read as Markdown.

The docstrings are written for Python's ``help()`` in reStructuredText: simple tables (rows of
``=`` borders), roles (:func:`name`), double-backtick literals, ``::`` literal blocks and one
``.. code-block::`` directive. mkdocstrings renders Markdown, where a border line under text
would be a heading. This rewrites each docstring's text before it is rendered; the code is
untouched. ``mkdocs.yml`` loads it as a griffe extension.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_BORDER = re.compile(r"^(\s*)(=+)((?:\s+=+)+)\s*$")
_ROLE = re.compile(r":(?:func|class|mod|meth|attr|data|obj|exc):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+?)``")
_FENCED = "\0"
"""Marks a line of a fenced block while the text is rewritten: no inline rewriting there."""
_CODE_BLOCK = re.compile(r"^(\s*)\.\. code-block::\s*(\w+)\s*$")


def _columns(border: str) -> list[tuple[int, int]]:
    return [(m.start(), m.end()) for m in re.finditer(r"=+", border)]


def _table(lines: list[str]) -> list[str]:
    """A reST simple table (its border lines included) as a Markdown table."""
    columns = _columns(lines[0])
    borders = [i for i, line in enumerate(lines) if _BORDER.match(line)]
    header_end = borders[1] if len(borders) > 2 else None
    rows: list[list[str]] = []
    header: list[str] | None = None
    for i, line in enumerate(lines):
        if i in borders:
            if i == header_end and rows:
                header, rows = rows[-1], rows[:-1]
            continue
        cells = []
        for k, (start, _) in enumerate(columns):
            end = columns[k + 1][0] if k + 1 < len(columns) else len(line)
            cells.append(line[start:end].strip())
        if rows and not cells[0] and not (header_end is not None and i < header_end):
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells, strict=True)]
        else:
            rows.append(cells)
    if header is None:
        header = [""] * len(columns)
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return ["", *out, ""]


def rst_to_markdown(text: str) -> str:
    """The docstring ``text`` with its reST constructs written as Markdown."""
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if _BORDER.match(line):
            j = i + 1
            borders = 1
            while j < len(lines):
                if _BORDER.match(lines[j]):
                    borders += 1
                    if j + 1 >= len(lines) or not lines[j + 1].strip() or borders == 3:
                        break
                j += 1
            out += _table(lines[i : j + 1])
            i = j + 1
            continue
        match = _CODE_BLOCK.match(line)
        if match:
            indent, language = match.groups()
            block = []
            i += 1
            while i < len(lines) and (not lines[i].strip() or lines[i].startswith(indent + " ")):
                block.append(lines[i])
                i += 1
            while block and not block[-1].strip():
                block.pop()
            while block and not block[0].strip():
                block.pop(0)
            width = min(len(b) - len(b.lstrip()) for b in block if b.strip())
            fence = [f"{indent}```{language}", *(b[width:] for b in block), f"{indent}```", ""]
            out += [_FENCED + b for b in fence]
            continue
        if line.rstrip().endswith("::"):
            line = line.rstrip()[:-1]
        out.append(line)
        i += 1
    return "\n".join(_inline(line) for line in out)


def _inline(line: str) -> str:
    if line.startswith(_FENCED):
        return line[len(_FENCED) :]
    line = _ROLE.sub(lambda m: f"`{m.group(1)}`", line)
    return _LITERAL.sub(lambda m: f"`{m.group(1)}`", line)


class RstDocstrings(griffe.Extension):
    """Rewrite every docstring griffe loads (see the module docstring)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj.docstring.value)
