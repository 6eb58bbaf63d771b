"""``learnsees-bench`` for tests that read what a command did rather than how the console
script starts: the command runs in the test's process (typer's runner), through the same
error handling as the script (one ``error:`` line and exit status 2 for bad input).

A command's runs are processes of their own all the same, forked from the executor's fork
server (:class:`benchmarks.executors.LocalExecutor`). What a fresh interpreter would add is
only its own imports (torch among them) and a fork server of its own: about 3 s and 5 s of
CPU a call. Tests about the script itself (its signals, its import path, plugins found on
``PYTHONPATH``) start it as a process.
"""

from __future__ import annotations

import subprocess

from typer.testing import CliRunner

from benchmarks.cli import app


def bench(*args: object, env: dict[str, str | None] | None = None
          ) -> subprocess.CompletedProcess[str]:
    """``learnsees-bench ARGS`` as its exit status, standard output and standard error; ``env``
    sets (or, for None, removes) variables for the call only. An exception other than the
    command's own exit is raised, not turned into an exit status."""
    result = CliRunner().invoke(app, [str(a) for a in args], env=env)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return subprocess.CompletedProcess(list(args), result.exit_code, result.stdout,
                                       result.stderr)
