"""Compatibility of safety-gymnasium 1.0.0 with Python 3.11 and numpy 2 (DESIGN section 8).

:func:`prepare_safety_gymnasium` applies the fixes below before anything imports
``safety_gymnasium`` (OmniSafe imports it too, so before ``import omnisafe`` as well). It is
idempotent and touches no file of the installed package. A script need not call it:
:mod:`envs.import_hook`, which gymnasium's plugin hook installs, applies the same fixes when
``safety_gymnasium`` is imported, so ``import safety_gymnasium`` and ``import omnisafe`` work as
a script's first line.

What it fixes, and what was checked:

1. On Python 3.11 ``import safety_gymnasium`` fails with ``ValueError: mutable default <class
   'numpy.ndarray'> for field color is not allowed``: its dataclasses take colours from
   ``safety_gymnasium/assets/color.py`` (``COLOR``, numpy arrays) as field defaults, and since
   Python 3.11 dataclasses reject every unhashable default. We load ``assets/color.py`` and
   ``assets/group.py`` from their files under their own module names, before the package runs,
   and replace each array value by a view of :class:`HashableArray` (an ndarray with identity
   hashing). Values, dtype and shape are unchanged, so rendering and observations are too.
   ``GROUP`` holds ints (hashable already); it is loaded first all the same, so both asset
   modules the dataclasses read come from here.
2. numpy 2: ``Builder.step`` runs ``np.array(action, copy=False)``, which numpy 2 refuses for a
   list or tuple action. Our PointGoal1 task hands it ``np.asarray(action)``, which gives the
   same array as numpy 1 did; raw ``safety_gymnasium`` needs an ndarray action.
3. MuJoCo 3.3: ``MjModel.jnt`` takes an int or a name only, and ``BaseAgent._init_jnt_sensors``
   hands it a sensor's ``objid``, a one-element array, so building any robot with a joint sensor
   (Car: ``ballquat_rear``) raised ``TypeError`` and ``safety_gymnasium.make("SafetyCarGoal1-v0")``
   failed. While that method runs, the agent's model answers ``jnt(array([i]))`` as ``jnt(i)``;
   nothing else changes (the sensor lists it fills are those of MuJoCo 2, where it ran).
4. gymnasium 0.29.1's environment checker (``gymnasium.utils.env_checker.check_env``) uses no
   name removed in numpy 2 on its path: it runs unchanged on every task (tests/envs).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

_ASSET_MODULES = ("color", "group")

INSTALL_HINT = (
    'pip install "learnsees-bench[safety]" && '
    "pip install --no-deps safety-gymnasium==1.0.0 omnisafe==0.5.0"
)
"""How to add safety-gymnasium and OmniSafe to an environment that lacks them: their real needs
(the ``safety`` extra of ``pyproject.toml``), then the two packages without their stale pins
(pygame 2.1.0, mujoco 2.3.3, gymnasium 0.28.1, pandas 2.0.3 do not install on Python 3.11)."""


def require(module: str) -> None:
    """Raise ``ModuleNotFoundError`` in one line saying how to install ``module`` if it is
    absent (``safety_gymnasium`` or ``omnisafe``, which ``pip install .`` cannot bring)."""
    if importlib.util.find_spec(module) is None:
        raise ModuleNotFoundError(f"{module} is not installed here: {INSTALL_HINT}", name=module)


class HashableArray(np.ndarray):
    """An ndarray that hashes by identity, so dataclasses accept it as a field default."""

    __hash__ = object.__hash__  # type: ignore[assignment]


def _asset_module(package_dir: Path, name: str) -> ModuleType:
    full_name = f"safety_gymnasium.assets.{name}"
    module = sys.modules.get(full_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(
            full_name, package_dir / "assets" / f"{name}.py"
        )
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot locate {full_name} in {package_dir}")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[full_name] = module
    return module


class _JointIdModel:
    """An ``MjModel`` whose ``jnt`` also takes a one-element id array (item 3 above)."""

    def __init__(self, model: Any) -> None:
        self._model = model

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def jnt(self, key: Any) -> Any:
        if not isinstance(key, str):
            key = int(np.asarray(key).reshape(-1)[0])
        return self._model.jnt(key)


def patch_joint_sensors() -> None:
    """Let ``BaseAgent._init_jnt_sensors`` build joint sensors under MuJoCo 3.3 (item 3)."""
    from safety_gymnasium.bases.base_agent import BaseAgent
    from safety_gymnasium.world import Engine

    original = BaseAgent._init_jnt_sensors
    if getattr(original, "_learnsees_patched", False):
        return

    def _init_jnt_sensors(self: Any) -> None:
        engine = self.engine
        self.engine = Engine(_JointIdModel(engine.model), engine.data)
        try:
            original(self)
        finally:
            self.engine = engine

    _init_jnt_sensors._learnsees_patched = True  # type: ignore[attr-defined]
    BaseAgent._init_jnt_sensors = _init_jnt_sensors


def prepare_assets(package_dir: Path) -> None:
    """Load safety_gymnasium's colour and group tables, arrays made hashable (item 1).

    ``package_dir`` is the installed package's folder; nothing of the package itself runs.
    """
    for name in _ASSET_MODULES:
        module = _asset_module(package_dir, name)
        for table in vars(module).values():
            if not isinstance(table, dict):
                continue
            for key, value in table.items():
                if isinstance(value, np.ndarray) and not isinstance(value, HashableArray):
                    table[key] = value.view(HashableArray)


def prepare_safety_gymnasium() -> None:
    """Make ``import safety_gymnasium`` work on Python 3.11 (see the module docstring)."""
    if "safety_gymnasium" in sys.modules:
        patch_joint_sensors()
        return
    require("safety_gymnasium")
    spec = importlib.util.find_spec("safety_gymnasium")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("safety_gymnasium is not a package here")
    prepare_assets(Path(next(iter(spec.submodule_search_locations))))
    patch_joint_sensors()
