"""Algorithms from other installed distributions: the entry-point group
``learnsees_bench.algorithms`` (DESIGN section 10).

A distribution registers an algorithm in its ``pyproject.toml``::

    [project.entry-points."learnsees_bench.algorithms"]
    my-algo = "my_package.algo:ENTRY"

where ``ENTRY`` is a :class:`benchmarks.algorithms.AlgorithmEntry`, the protocol of the
built-in algorithms. Suites then name ``my-algo`` (or ``my-algo@<preset>``) like a built-in.

Discovery reads installed metadata only (``importlib.metadata``: each ``.dist-info``'s
``entry_points.txt``); the module an entry point names is imported by :func:`load_plugin`
alone, when the algorithm is run, re-evaluated or listed with its details. A plugin name that
is a built-in's, or that two distributions register, is a one-line UserError naming both.

A plugin run's ``run.json`` gets ``algorithm_source`` (:func:`source_record`): the
distribution, its version and, where pip recorded one (PEP 610 ``direct_url.json`` in the
``.dist-info``), the URL it was installed from and its VCS commit (``vcs_info.commit_id``).
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from importlib import metadata
from typing import Any

from benchmarks.errors import UserError

GROUP = "learnsees_bench.algorithms"
"""The entry-point group plugins register their algorithms in."""


@dataclass(frozen=True)
class PluginRef:
    """One registered plugin algorithm, as its distribution's metadata declares it (nothing
    of it imported)."""

    name: str
    """The algorithm name suites use (the entry point's name)."""
    value: str
    """``module:ATTR`` of its AlgorithmEntry."""
    distribution: str
    """The distribution that registers it (its METADATA ``Name``)."""
    version: str
    """That distribution's version."""
    direct_url: Mapping[str, Any] | None = None
    """The distribution's PEP 610 ``direct_url.json``, when pip recorded one."""

    def describe(self) -> str:
        """``"<distribution> <version> (<name> = <module:ATTR>)"``, for errors and listings."""
        return f"{self.distribution} {self.version} ({self.name} = {self.value})"


def _direct_url(dist: metadata.Distribution) -> Mapping[str, Any] | None:
    text = dist.read_text("direct_url.json")
    if not text:
        return None
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        return None
    return data if isinstance(data, dict) else None


@cache
def discover(builtins: tuple[tuple[str, str], ...]) -> dict[str, PluginRef]:
    """Every plugin algorithm installed here, by name, read from metadata only.

    ``builtins``: ``(name, module:ATTR)`` of the built-in algorithms; a plugin that reuses one
    of their names, or a name that two distributions register, is a UserError naming both.
    """
    found: dict[str, PluginRef] = {}
    reserved = dict(builtins)
    for point in metadata.entry_points(group=GROUP):
        dist = point.dist
        ref = PluginRef(
            name=point.name,
            value=point.value,
            distribution=dist.metadata["Name"] if dist is not None else "(unknown distribution)",
            version=dist.version if dist is not None else "(unknown version)",
            direct_url=_direct_url(dist) if dist is not None else None,
        )
        base = ref.name.split("@", 1)[0]
        if base != ref.name or not ref.name:
            raise UserError(f"plugin algorithm {ref.describe()}: its name must not hold '@' "
                            "(presets are the entry's own)")
        if base in reserved or base.startswith("omnisafe:"):
            builtin = reserved.get(base, "baselines.omnisafe_runner:entry_for")
            raise UserError(
                f"plugin algorithm {ref.name!r} of {ref.describe()} reuses the name of the "
                f"built-in algorithm {base!r} ({builtin}): rename the plugin's entry point"
            )
        if ref.name in found:
            raise UserError(
                f"two plugins register the algorithm {ref.name!r}: {found[ref.name].describe()} "
                f"and {ref.describe()}: uninstall one or rename its entry point"
            )
        found[ref.name] = ref
    return found


def load_plugin(ref: PluginRef) -> Any:
    """Import the plugin's module and return its AlgorithmEntry (the only place a plugin's
    code is imported); a module that fails to import or names no AlgorithmEntry is a
    UserError naming the plugin."""
    from benchmarks.algorithms import AlgorithmEntry

    module_name, _, attr = ref.value.partition(":")
    try:
        module = importlib.import_module(module_name)
        entry = getattr(module, attr) if attr else module
    except Exception as exc:  # the plugin's own code: say whose it is
        raise UserError(
            f"plugin algorithm {ref.describe()} does not load: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(entry, AlgorithmEntry):
        raise UserError(f"plugin algorithm {ref.describe()} is not an AlgorithmEntry "
                        f"(it is a {type(entry).__name__})")
    return entry


def source_record(ref: PluginRef) -> dict[str, Any]:
    """``run.json``'s ``algorithm_source`` of a plugin run: kind, distribution, version,
    entry point and, from PEP 610 ``direct_url.json``, ``url`` and ``commit`` (None where pip
    recorded none, e.g. an install from an index)."""
    direct = ref.direct_url or {}
    vcs = direct.get("vcs_info")
    vcs = vcs if isinstance(vcs, dict) else {}
    return {
        "kind": "plugin",
        "distribution": ref.distribution,
        "version": ref.version,
        "entry_point": f"{ref.name} = {ref.value}",
        "url": direct.get("url"),
        "commit": vcs.get("commit_id"),
    }
