"""What produced a run: package versions and the git commit of the code (for ``run.json``)."""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "learnsees-bench", "numpy", "torch", "gymnasium", "mujoco", "dm-control",
    "safety-gymnasium", "omnisafe", "gpytorch", "stable-baselines3", "mcap", "ray",
    "orjson", "zstandard",
)
"""Distributions whose versions every run records (orjson and zstandard write the log's bytes)."""

_SOURCE = Path(__file__).resolve().parent.parent


def package_versions() -> dict[str, str | None]:
    """``{"python": ..., "<distribution>": version or None when not installed}``."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_state() -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": tracked files differ from it (or None)}`` of the
    checkout this package runs from; both None outside a git checkout."""
    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["git", "-C", str(_SOURCE), *args], capture_output=True, text=True, timeout=10
        )

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        dirty = git("diff", "--quiet", "HEAD", "--").returncode != 0
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": None, "dirty": None}
    return {"commit": head.stdout.strip(), "dirty": dirty}


def version_differences(recorded: dict[str, Any]) -> list[str]:
    """``"<name> <recorded> (recorded) != <here>"`` for each version a run recorded that
    differs from this installation's (:func:`package_versions`), in ``recorded``'s order."""
    here = package_versions()
    return [
        f"{name} {value} (recorded) != {here.get(name)}"
        for name, value in recorded.items()
        if name in here and here[name] != value
    ]
