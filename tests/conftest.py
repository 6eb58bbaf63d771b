"""Settings for the whole test session: each test process its own temporary folder.

The suite runs on every core (pytest-xdist, ``-n auto`` in pyproject.toml); each worker is a
process of its own, with its own ``tmp_path`` folders (pytest's ``popen-gwN``) and, from here,
its own ``TMPDIR``: a check that the verifier left nothing in the temporary folder sees this
process's verifiers only, never another worker's. A recorded run that several tests read is made
once for the whole session, whichever worker asks first (:func:`shared`).
"""

from __future__ import annotations

import fcntl
import multiprocessing.util
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """torch in a test process computes on one thread, as every run does (``torch_threads``;
    the runs set it themselves). With ``-n auto`` each core has a worker already: two torch
    threads per worker on a two-core machine spin on each other, and a small gpytorch or
    ensemble step takes ten to twenty times as long."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session", autouse=True)
def _own_temporary_folder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """``TMPDIR`` (inherited by the command lines the tests start) is a fresh folder of this
    process, removed at the end; its path stays short, as Ray puts its sockets under it."""
    tmp_path_factory.getbasetemp()  # pytest's own folders stay where they were
    # so does multiprocessing's (the fork server's socket), which it removes at exit, after us
    multiprocessing.util.get_temp_dir()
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


Make = Callable[[Path], None]
Shared = Callable[[str, Make], Path]


@pytest.fixture(scope="session")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Shared:
    """``shared(name, make)``: the folder ``make`` filled, made once in this test session.

    The folder lies beside the workers' own ones (pytest-xdist gives each worker
    ``<run>/popen-gwN``), so every worker of the session finds it; a file lock makes the
    others wait while one fills it. A folder whose ``make`` failed is made again by the next
    test that asks. Tests only read it: one that changes files works on a copy."""
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if "PYTEST_XDIST_WORKER" in os.environ else base) / "shared"
    root.mkdir(exist_ok=True)

    def get(name: str, make: Make) -> Path:
        folder = root / name
        with (root / f"{name}.lock").open("w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            if not (root / f"{name}.done").exists():
                shutil.rmtree(folder, ignore_errors=True)
                folder.mkdir()
                make(folder)
                (root / f"{name}.done").touch()
        return folder

    return get
