"""The numeric regime: the processor-dependent code paths a run's numeric libraries take.

torch's ATen kernels, MKL's matrix products, oneDNN's primitives and numpy's universal
functions each pick their code at load time by the processor they find (SSE, AVX2, AVX-512,
...). The paths give results that differ in their last bits, and an RL trajectory amplifies
those bits within a few episodes: without a regime, a rerun reproduces a run byte for byte
only on the processor kind that made it. A regime pins every such choice to one target, so
that the same config and seed give the same ``steps.mcap`` on every processor that has it.

Regime 1 pins each library to its AVX2 path, which every x86-64 processor of the last decade
has (Intel since Haswell, 2013; AMD since Excavator, 2015):

======================== ================================ ==============================
variable                 value                            what it pins
======================== ================================ ==============================
ATEN_CPU_CAPABILITY      ``avx2``                         torch's vectorised CPU kernels
MKL_CBWR                 ``AVX2``                         MKL's conditional numerical
                                                          reproducibility branch (torch's
                                                          matrix products)
ONEDNN_MAX_CPU_ISA       ``AVX2``                         oneDNN's instruction set ceiling
NPY_DISABLE_CPU_FEATURES ``X86_V4 AVX512_ICL AVX512_SPR`` numpy's AVX-512 dispatch targets
                                                          (numpy 2.4's names), so numpy
                                                          runs its AVX2 (X86_V3) loops
======================== ================================ ==============================

The libraries read these variables once, when they load, so a regime is an environment a
process starts with: the executors start each run's process with it (forked here from a
server started with it, a Ray task's ``runtime_env``), ``verify`` re-evaluates and re-runs
each seed under the regime its ``run.json`` recorded (``numeric_regime``), and a value the
user's environment set for one of these variables is replaced, never kept.
``OPENBLAS_CORETYPE`` and ``OPENBLAS_L2_SIZE`` stay as the machine sets them: some machines
set them for correctness, and the regime does not touch them.

Regime ``None`` is the environment as it is: what the runs made before the regime had, and
what a rerun of such a run gets (it reproduces on the processor kind it was made on).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from benchmarks.errors import UserError

REGIMES: Mapping[int, Mapping[str, str]] = {
    1: {
        "ATEN_CPU_CAPABILITY": "avx2",
        "MKL_CBWR": "AVX2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    },
}
"""Each regime's variables and values."""

CURRENT = 1
"""The regime new runs get."""

PINNED = tuple(sorted({name for variables in REGIMES.values() for name in variables}))
"""Every variable some regime pins, recorded in ``run.json`` whatever its value."""


def variables(regime: int | None) -> dict[str, str]:
    """The environment variables of ``regime`` (none for ``None``); UserError for a regime
    this version does not know (a run recorded by a newer version)."""
    if regime is None:
        return {}
    if regime not in REGIMES:
        known = ", ".join(str(r) for r in REGIMES)
        raise UserError(
            f"numeric regime {regime!r} is not known to this version of learnsees-bench "
            f"(known: {known}); install the version that recorded the run"
        )
    return dict(REGIMES[regime])


@contextmanager
def applied(regime: int | None) -> Iterator[None]:
    """While open, ``os.environ`` holds ``regime``'s variables (replacing any value set), so
    that processes started inside it load their numeric libraries under it; restored after."""
    pinned = variables(regime)
    before = {name: os.environ.get(name) for name in pinned}
    os.environ.update(pinned)
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def record(environ: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``{"regime": N or None, "variables": {name: value or None}}`` of this process's
    environment: the regime whose variables it holds exactly, for ``run.json``."""
    environ = os.environ if environ is None else environ
    found = {name: environ.get(name) for name in PINNED}
    regime = next(
        (number for number, pinned in REGIMES.items()
         if all(found.get(name) == value for name, value in pinned.items())),
        None,
    )
    return {"regime": regime, "variables": found}


def recorded_regime(run_config: Mapping[str, Any]) -> int | None:
    """The regime a ``run.json`` says its run had (None before the regime was recorded)."""
    record_ = run_config.get("numeric_regime")
    if not isinstance(record_, Mapping):
        return None
    regime = record_.get("regime")
    return regime if isinstance(regime, int) else None
