"""Settings for the whole test session: each test process its own temporary folder.

The suite runs on every core (pytest-xdist, ``-n auto`` in pyproject.toml); each worker is a
process of its own, with its own ``tmp_path`` folders (pytest's ``popen-gwN``) and, from here,
its own ``TMPDIR``: a check that the verifier left nothing in the temporary folder sees this
process's verifiers only, never another worker's.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator

import pytest


@pytest.fixture(scope="session", autouse=True)
def _own_temporary_folder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """``TMPDIR`` (inherited by the command lines the tests start) is a fresh folder of this
    process, removed at the end; its path stays short, as Ray puts its sockets under it."""
    tmp_path_factory.getbasetemp()  # pytest's own folders stay where they were
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    folder = tempfile.mkdtemp(prefix=f"lsb-{worker}-")
    before = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = folder
    tempfile.tempdir = None  # gettempdir() reads TMPDIR again
    try:
        yield
    finally:
        if before is None:
            del os.environ["TMPDIR"]
        else:
            os.environ["TMPDIR"] = before
        tempfile.tempdir = None
        shutil.rmtree(folder, ignore_errors=True)

