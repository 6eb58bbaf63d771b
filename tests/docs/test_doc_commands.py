"""Every command line the README and the documentation site show parses (issue 38, items 3, 7).

A ``learnsees-bench`` line is parsed by the command line's own parser (click, through typer),
options and values checked, nothing run; a ``python -m`` module's or an example script's line by
its own ``argparse`` parser, stopped right after parsing; a ``make`` line names a target of the
Makefile. Any other command in a shell block must be one of ``OTHER_PROGRAMS``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import re
import sys
from pathlib import Path
from typing import Any

import pytest
import typer
from markdown_blocks import ROOT, argv, blocks, inline_commands, shell_lines, strip_prefix

from benchmarks.cli import app

OTHER_PROGRAMS = {
    "sha256sum": "coreutils: the numeric regime's page hashes the logs it wrote",
    "sudo": "the board page's browser test needs Debian's chromium and chromium-driver",
    "pip": "installing into one's own environment (test_optional_stack checks the hint)",
}


def documented_commands() -> list[tuple[str, str]]:
    commands = list(inline_commands())
    for block in blocks():
        if block.language in ("", "bash", "sh", "console"):
            commands += [(block.where, line) for line in shell_lines(block.text)]
    return commands


COMMANDS = documented_commands()


class _Parsed(Exception):
    """Raised by the patched ``parse_args`` once the arguments parsed."""


def check_learnsees_bench(words: list[str]) -> None:
    group: Any = typer.main.get_command(app)
    name, rest = words[0], words[1:]
    assert name in group.commands, f"no subcommand {name!r}"
    if rest:  # a subcommand named alone in prose ("`learnsees-bench run`") is not a call
        group.commands[name].make_context(name, rest)


def check_python(words: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    if words[0] == "-m":
        module_name, args = words[1], words[2:]
        spec = importlib.util.find_spec(module_name)
        assert spec is not None and spec.origin, f"no module {module_name}"
        source = Path(spec.origin).read_text()
        load = lambda: importlib.import_module(module_name)  # noqa: E731
    else:
        path, args = ROOT / words[0], words[1:]
        assert path.is_file(), f"no script {words[0]}"
        source = path.read_text()

        def load() -> Any:
            spec = importlib.util.spec_from_file_location(path.stem, path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module

    if "argparse" not in source:  # reads sys.argv itself: only its entry point is checked
        assert "def main(" in source
        return
    module = load()
    original = argparse.ArgumentParser.parse_args

    def parse_only(self: argparse.ArgumentParser, *a: Any, **k: Any) -> Any:
        raise _Parsed(original(self, *a, **k))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_only)
    monkeypatch.setattr(sys, "argv", [words[0], *args])
    takes_argv = "def main(argv" in source
    with pytest.raises(_Parsed):
        module.main(args) if takes_argv else module.main()


def check_make(words: list[str]) -> None:
    makefile = (ROOT / "Makefile").read_text()
    targets = set(re.findall(r"^([a-z][\w-]*):", makefile, re.M))
    for target in words:
        assert target in targets, f"no Makefile target {target!r}"


@pytest.mark.parametrize(("where", "command"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_documented_command_parses(
    where: str, command: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    line = strip_prefix(command)
    words = argv(line)
    if words[0] == "learnsees-bench":
        check_learnsees_bench(words[1:])
    elif words[0] == "python":
        check_python(words[1:], monkeypatch)
    elif words[0] == "make":
        check_make(words[1:])
    else:
        assert words[0] in OTHER_PROGRAMS, f"{where}: {command!r} is not a command of the suite"


def test_commands_are_found() -> None:
    # The extraction itself: the README's two commands and the tour's lines are among them.
    lines = {strip_prefix(c) for _, c in COMMANDS}
    assert {"make bench", "make test", "learnsees-bench tasks"} <= lines
    assert len(COMMANDS) > 60


def test_a_wrong_command_line_is_caught() -> None:
    with pytest.raises(Exception, match="--no-such-option"):
        check_learnsees_bench(["run", "suite.toml", "--no-such-option"])
