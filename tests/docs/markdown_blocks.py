"""The fenced blocks and command lines of the README and the documentation site."""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGES: tuple[Path, ...] = (
    ROOT / "README.md",
    *sorted(p for p in (ROOT / "docs").rglob("*.md") if "hooks" not in p.parts),
)
NOT_RUN = re.compile(r"<!-- snippet: not run \((.+?)\) -->\s*$")
_FENCE = re.compile(r"^( *)```(\w*)\n(.*?)^\1```", re.S | re.M)
_INLINE = re.compile(r"(?<!`)`([^`]+)`(?!`)")
RUNNERS = ("learnsees-bench ", "python -m ", "python examples/", "make ")
"""How a command line of the suite starts (after ``.venv/bin/`` and variable assignments)."""


@dataclass(frozen=True)
class Block:
    """A fenced block: its page, line, language (the info string) and text."""

    page: Path
    line: int
    language: str
    text: str
    not_run: str | None
    """The reason the page gives for not running it, or None."""

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks() -> list[Block]:
    found = []
    for page in PAGES:
        text = page.read_text()
        for match in _FENCE.finditer(text):
            before = text[: match.start()].rstrip("\n").rsplit("\n", 1)[-1]
            marker = NOT_RUN.search(before)
            indent = len(match.group(1))
            body = "\n".join(line[indent:] for line in match.group(3).splitlines())
            found.append(
                Block(
                    page=page,
                    line=text[: match.start()].count("\n") + 1,
                    language=match.group(2),
                    text=body,
                    not_run=marker.group(1) if marker else None,
                )
            )
    return found


def shell_lines(text: str) -> list[str]:
    """A shell block's command lines: continuations joined, comments and blank lines dropped."""
    joined = re.sub(r"\\\n\s*", " ", text)
    lines = []
    for line in joined.splitlines():
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            lines.append(line)
    return lines


def inline_commands() -> list[tuple[str, str]]:
    """(where, command) for every inline code span of prose that is a suite command line."""
    found = []
    for page in PAGES:
        text = _FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), page.read_text())
        for match in _INLINE.finditer(text):
            command = " ".join(match.group(1).split())
            if strip_prefix(command).startswith(RUNNERS):
                line = text[: match.start()].count("\n") + 1
                found.append((f"{page.relative_to(ROOT)}:{line}", command))
    return found


def strip_prefix(command: str) -> str:
    """The command without leading ``VAR=value`` assignments and ``.venv/bin/``."""
    words = command.split(" ")
    while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", words[0]):
        words.pop(0)
    return " ".join(words).removeprefix(".venv/bin/")


def argv(command: str) -> list[str]:
    """A documented command's arguments as a parser gets them: ``[--opt X]`` taken as given,
    ``<placeholder>`` and ``A|B`` alternatives as one value, ``X...`` as ``X``, a one-letter
    metavariable (``N``) as 1."""
    command = re.sub(r"<[^>]*>", "x", command)
    command = command.replace("[", " ").replace("]", " ")
    words = []
    for word in shlex.split(command):
        word = word.removesuffix("...")
        if "|" in word and not word.startswith("-"):
            word = word.split("|")[0]
        if re.fullmatch(r"[A-Z]", word):  # N, K, E: a count, a seed, epochs
            word = "1"
        words.append(word)
    return words
