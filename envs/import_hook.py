"""``import safety_gymnasium`` and ``import omnisafe`` as a script's first line (DESIGN section 8).

:mod:`envs.compat` holds the fixes that safety-gymnasium 1.0.0 needs on Python 3.11, numpy 2
and MuJoCo 3.3; this module applies them without a call of ours before the import. gymnasium
runs the suite's ``gymnasium.envs`` entry point (:func:`envs.register_tasks`) when it is first
imported, and that calls :func:`install`:

- where ``safety_gymnasium`` is being imported at that moment (its ``__init__`` imports
  gymnasium before any of its own modules, and so triggered the entry point), its colour and
  group tables are prepared at once, before its dataclasses read them;
- otherwise a finder goes first on ``sys.meta_path``: it prepares the tables when
  ``safety_gymnasium`` is imported later, and patches ``BaseAgent`` once
  ``safety_gymnasium.bases.base_agent`` has run (the Car robot's joint sensors).

The finder finds nothing itself (the import system's own finders load every module, from the
installed files, unchanged), so what runs is exactly what
:func:`envs.compat.prepare_safety_gymnasium` runs. This module imports nothing heavy: gymnasium
loads it on every import, and numpy comes only with ``envs.compat``, when safety_gymnasium is
imported.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

PACKAGE = "safety_gymnasium"
BASE_AGENT = "safety_gymnasium.bases.base_agent"
_COLOR = "safety_gymnasium.assets.color"


class _PatchAfterExec(importlib.abc.Loader):
    """Runs the wrapped loader, then patches ``BaseAgent`` (envs.compat item 3)."""

    def __init__(self, loader: Any) -> None:
        self._loader = loader

    def __getattr__(self, name: str) -> Any:
        return getattr(self._loader, name)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        result: ModuleType | None = self._loader.create_module(spec)
        return result

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        from envs.compat import patch_joint_sensors

        patch_joint_sensors()


class SafetyGymnasiumFinder(importlib.abc.MetaPathFinder):
    """Applies envs.compat's fixes as safety_gymnasium is imported; loads nothing itself."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in (PACKAGE, BASE_AGENT):
            return None
        spec = _spec_from_other_finders(self, fullname, path, target)
        if spec is None:
            return None
        if fullname == PACKAGE:
            if spec.submodule_search_locations:
                from envs.compat import prepare_assets

                prepare_assets(Path(next(iter(spec.submodule_search_locations))))
            return spec
        if spec.loader is not None:
            spec.loader = _PatchAfterExec(spec.loader)
        return spec


def _spec_from_other_finders(
    me: object, fullname: str, path: Sequence[str] | None, target: ModuleType | None
) -> importlib.machinery.ModuleSpec | None:
    for finder in sys.meta_path:
        find_spec = getattr(finder, "find_spec", None)
        if finder is me or find_spec is None:
            continue
        spec: importlib.machinery.ModuleSpec | None = find_spec(fullname, path, target)
        if spec is not None:
            return spec
    return None


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once), and prepare an import under way."""
    if not any(isinstance(finder, SafetyGymnasiumFinder) for finder in sys.meta_path):
        sys.meta_path.insert(0, SafetyGymnasiumFinder())
    package = sys.modules.get(PACKAGE)
    if package is not None and _COLOR not in sys.modules:
        # safety_gymnasium's __init__ is running (it imported gymnasium, which called us):
        # its assets are not loaded yet, so preparing them now is still in time.
        spec = getattr(package, "__spec__", None)
        if spec is not None and spec.submodule_search_locations:
            from envs.compat import prepare_assets

            prepare_assets(Path(next(iter(spec.submodule_search_locations))))
