"""The installed environment is exactly the lock: ``pip freeze`` against requirements.lock.

``make venv`` installs ``requirements.lock`` and ``requirements-nodeps.lock`` with
``--require-hashes`` and writes their sha256 into ``.venv/.locked``. Only an environment built
that way, from the current locks, can be compared; any other (a hand-made one, or one built
from an older lock) is skipped with the reason.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.lockfile import LOCK, NODEPS, NODEPS_LOCK, canonical, pins
from benchmarks.submission import sha256_file

ROOT = Path(__file__).resolve().parents[2]
STAMP = Path(sys.prefix) / ".locked"


def test_the_locks_pin_every_requirement_to_hashes():
    locked = pins(ROOT / LOCK)
    nodeps = pins(ROOT / NODEPS_LOCK)
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        name = line.split("#")[0].strip()
        if name:
            bare = canonical(name.split("[")[0].split("=")[0].split(">")[0].split("<")[0])
            assert bare in locked, f"{name} is not in {LOCK}"
    assert locked["torch"] == "2.13.0+cpu"
    assert nodeps == {canonical(s.split("==")[0]): s.split("==")[1] for s in NODEPS}
    for lock in (LOCK, NODEPS_LOCK):
        text = (ROOT / lock).read_text()
        blocks = [b for b in text.split("\n") if b and b[0].isalnum()]
        assert len(blocks) == len(pins(ROOT / lock))  # every pin line is name==version
        assert text.count("--hash=sha256:") >= len(blocks)
        assert "file://" not in text and "--find-links" not in text  # no machine's own paths


def test_pip_freeze_is_the_lock():
    if not STAMP.is_file():
        pytest.skip(f"not a venv built by `make venv` from the locks (no {STAMP.name})")
    built = STAMP.read_text()
    for lock in (LOCK, NODEPS_LOCK):
        if sha256_file(ROOT / lock) not in built:
            pytest.skip(f"the venv was built from another {lock}: run `make venv`")
    frozen = subprocess.run(
        [sys.executable, "-m", "pip", "freeze", "--all", "--exclude-editable"],
        capture_output=True, text=True, check=True,
    ).stdout
    installed = {
        canonical(name): version
        for name, _, version in (line.partition("==") for line in frozen.splitlines())
        if version
    }
    expected = {**pins(ROOT / LOCK), **pins(ROOT / NODEPS_LOCK)}
    missing = {n: v for n, v in expected.items() if installed.get(n) != v}
    extra = {n: v for n, v in installed.items() if n not in expected}
    assert not missing and not extra, f"differs from the lock: {missing=} {extra=}"
