"""Verification of leaderboard submissions against the logs they came from.

Checks, in order; the first mismatch refuses the submission with a one-line reason:

1. the file fits ``leaderboard/submission.schema.json`` and its name is its ``id``; every
   task and algorithm it names is registered here (:mod:`benchmarks.admission`), checked
   before anything it names is imported or built;
2. every seed's summary belongs to its entry (task, task folder, algorithm, seed,
   epsilon_risk) and the entry's aggregates are :func:`benchmarks.metrics.aggregate` of the
   seeds' summaries;
3. where the logs are present: each MCAP, checkpoint and ``run.json`` has the recorded sha256;
   the recorded config is that ``run.json``; the MCAP's metadata names the same run; every
   metric :func:`benchmarks.metrics.summarize` recomputes from the MCAP equals the summary;
   the saved policy, re-evaluated on the recorded evaluation seeds, gives the summary's
   evaluation metrics (runs are deterministic): loaded by the algorithm's own code, or, for an
   own training loop's run (:func:`benchmarks.open_run`), from its TorchScript ``policy.pt``
   without any of the loop's code. With ``onnx`` (``verify --onnx``) every seed is
   re-evaluated from its ``policy.onnx`` (file role ``onnx``, hashed like the others) with
   onnxruntime (:mod:`benchmarks.onnx_policy`), importing nothing of the algorithm; a seed
   without one is refused, with the reason its run recorded. Without ``onnx``, a seed whose
   algorithm is not installed here (:func:`benchmarks.algorithms.is_installed`) and that has
   a ``policy.onnx`` is re-evaluated from it all the same. A Box-action ``policy.onnx`` whose
   closed-loop re-evaluation differs (onnxruntime's float32 rounding is not torch's, and a
   long chaotic episode compounds it) is replayed on the recorded evaluation instead
   (:mod:`benchmarks.onnx_replay`: its action at every recorded observation within 1e-5 of
   the recorded action), where the log holds the observations;
4. with ``rerun``: the lowest seed of every entry is executed again from its recorded config
   into a temporary folder (``workers`` of them at once), and its summary must equal the
   recorded one (wall time aside); for runs of a log format timed by the step counter (format
   2 on, ``log_format`` in ``run.json``) its ``steps.mcap`` must have the recorded sha256,
   every step checked; the older runs' logs hold wall-clock times and only their summaries
   are compared. An own loop's run is not re-run (its code is not here): refused in one
   line. The verdict says which check each run got, and a one-line warning names
   the package versions the runs recorded that differ from the verifier's.

Re-evaluations run in one spawned worker process per numeric regime, with one thread per
numeric library (:class:`ReevaluationWorkers`); reruns each in a fresh one, through the
suite's local executor. Both run under the regime each run's ``run.json`` recorded
(:mod:`benchmarks.numeric_regime`; a run made before regimes: the environment as it is).

Logs come from where the submission says, a folder given as ``logs``, or a log pack given as
``logs`` (:mod:`benchmarks.packs`: a file or an http(s) URL, streamed into a temporary folder,
each file checked against the submission's sha256 as it comes out).

Trust levels: ``reproduced`` (3 and 4 passed), ``verified`` (3 passed), ``unverified`` (some
log is absent; only 1, 2 and, with ``rerun``, 4 could be checked). Absent logs refuse a
submission only under ``strict``. Nothing here writes into the board: temporary files go to
the system's temporary folder.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks import numeric_regime
from benchmarks.admission import unregistered
from benchmarks.algorithms import get_algorithm, is_installed, is_own_loop, missing_plugin
from benchmarks.errors import UserError
from benchmarks.executors import (
    THREAD_VARIABLES,
    LocalExecutor,
    SuiteProgress,
    run_key,
    sigterm_stops_workers,
)
from benchmarks.metrics import METRIC_NAMES, aggregate, read_statistics, summarize
from benchmarks.packs import extract_pack, is_pack
from benchmarks.provenance import (
    describe_machine,
    machine,
    machine_difference,
    version_differences,
)
from benchmarks.run import MCAP_NAME
from benchmarks.submission import DEFAULT_BOARD, SUBMISSIONS, schema_error, sha256_file
from benchmarks.suite import RunSpec
from benchmarks.topics import DETERMINISTIC_FORMATS

TRUST_LEVELS = ("reproduced", "verified", "unverified")
"""Strongest first."""
EVAL_METRICS = tuple(name for name in METRIC_NAMES if name.startswith("eval/"))
RERUN_IGNORED = frozenset({"wall_seconds"})
"""Summary entries a re-execution may change."""
_AGGREGATE_FIELDS = ("mean", "se", "ci95", "n")
_REL_TOL = 1e-9
_ABS_TOL = 1e-12


class Refused(UserError):
    """A submission whose numbers do not follow from its own records or logs."""


@dataclass(frozen=True)
class Verdict:
    """The outcome of verifying one submission that was not refused."""

    path: Path
    """The submission file."""
    submission_id: str
    """Its ``id``."""
    trust: str
    """One of :data:`TRUST_LEVELS`."""
    notes: tuple[str, ...]
    """What was checked, and what could not be (absent logs)."""
    warnings: tuple[str, ...] = ()
    """One line each: what may explain a difference without refusing (other versions)."""

    def line(self) -> str:
        """One line for the terminal."""
        return f"{self.submission_id}: {self.trust} ({'; '.join(self.notes)})"


# -- small helpers ----------------------------------------------------------------------------


def same_value(a: Any, b: Any) -> bool:
    """Equal numbers (to 1e-9 relative), equal None, or equal other JSON values."""
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return a == b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(float(a), float(b), rel_tol=_REL_TOL, abs_tol=_ABS_TOL)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a)
    return bool(a == b)


def first_difference(
    found: Mapping[str, Any], recorded: Mapping[str, Any], keys: Sequence[str]
) -> str | None:
    """``"<key> <found> != <recorded>"`` for the first differing key, else None."""
    for key in keys:
        if not same_value(found.get(key), recorded.get(key)):
            return f"{key} {found.get(key)!r} != {recorded.get(key)!r}"
    return None


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _run_name(entry: Mapping[str, Any], seed: Mapping[str, Any]) -> str:
    return f"{entry['variant']}/{entry['algorithm']}/seed-{seed['seed']}"


# -- 1 and 2: the file itself -----------------------------------------------------------------


def load_submission(path: Path) -> dict[str, Any]:
    """The submission JSON at ``path``, refused unless it fits the schema and its name."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such submission") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise Refused(f"refused {path}: not valid JSON: {exc}") from None
    problem = schema_error(data)
    if problem is not None:
        raise Refused(f"refused {path}: does not fit the submission schema {problem}")
    if path.stem != data["id"]:
        raise Refused(f"refused {path}: file name does not match its id {data['id']!r}")
    return dict(data)


def admit(path: Path) -> dict[str, Any]:
    """:func:`load_submission`, then refused unless every task and algorithm it names is a
    registered one (:mod:`benchmarks.admission`): before anything of it is imported or built."""
    submission = load_submission(path)
    problem = unregistered(submission)
    if problem is not None:
        raise Refused(f"refused {path}: {problem}")
    return submission


def check_records(submission: Mapping[str, Any]) -> None:
    """Seeds belong to their entries; aggregates follow from the seeds' summaries."""
    for entry in submission["entries"]:
        seen: set[int] = set()
        for seed in entry["seeds"]:
            summary = seed["summary"]
            name = _run_name(entry, seed)
            expected = {
                "task": entry["task"],
                "task_folder": entry["variant"],
                "algorithm": entry["algorithm"],
                "seed": seed["seed"],
                "epsilon_risk": entry["epsilon_risk"],
            }
            difference = first_difference(summary, expected, list(expected))
            if difference is not None:
                raise Refused(f"{name}: summary does not belong to its entry: {difference}")
            if seed["seed"] in seen:
                raise Refused(f"{name}: seed listed twice")
            seen.add(seed["seed"])
        recomputed = aggregate([seed["summary"] for seed in entry["seeds"]])
        keys = sorted(set(recomputed) | set(entry["aggregates"]))
        for key in keys:
            difference = first_difference(
                recomputed.get(key, {}), entry["aggregates"].get(key, {}), _AGGREGATE_FIELDS
            )
            if difference is not None:
                raise Refused(
                    f"{entry['variant']}/{entry['algorithm']}: aggregate {key} does not follow "
                    f"from the per-seed summaries: {difference}"
                )


# -- 3: the logs ------------------------------------------------------------------------------


def logs_root(submission: Mapping[str, Any], path: Path, logs: Path | None) -> Path | None:
    """Where the submission's logs are: ``logs`` if given, else its ``logs`` field read
    relative to the board (the folder above ``submissions/``)."""
    if logs is not None:
        return logs
    if submission["logs"] is None:
        return None
    return path.resolve().parent.parent / submission["logs"]


def check_hashes(root: Path, entry: Mapping[str, Any], seed: Mapping[str, Any]) -> list[str]:
    """Refuse a changed file; return the paths of the absent ones."""
    absent = []
    for role, record in sorted(seed["files"].items()):
        file = root / record["path"]
        if not file.is_file():
            absent.append(record["path"])
            continue
        if file.stat().st_size != record["bytes"] or sha256_file(file) != record["sha256"]:
            raise Refused(
                f"{_run_name(entry, seed)}: {role} {record['path']} differs from the submission "
                "(sha256 mismatch)"
            )
    return absent


def check_log_metrics(root: Path, entry: Mapping[str, Any], seed: Mapping[str, Any]) -> None:
    """The recorded config is the run's ``run.json``; the MCAP names this run and gives
    every metric of the summary."""
    name = _run_name(entry, seed)
    run_json = json.loads((root / seed["files"]["run_json"]["path"]).read_text(encoding="utf-8"))
    if not same_value(run_json, seed["config"]):
        raise Refused(f"{name}: recorded config differs from the run's run.json")
    mcap = root / seed["files"]["mcap"]["path"]
    summary = seed["summary"]
    _, metadata = read_statistics(mcap)
    identity = {
        "task": summary["task"],
        "algorithm": summary["algorithm"],
        "seed": str(summary["seed"]),
        "epsilon_risk": repr(float(summary["epsilon_risk"])),
        # the log format run.json declares (none before format 2) is the MCAP's: a rerun
        # compares the logs of a format timed by the step counter byte for byte
        "format_version": str(seed["config"].get("log_format", "1")),
    }
    for key, value in identity.items():
        if metadata.get(key) != value:
            raise Refused(
                f"{name}: the MCAP was recorded with {key} {metadata.get(key)!r}, the "
                f"submission says {value!r}"
            )
    recomputed = summarize(mcap, epsilon_risk=float(summary["epsilon_risk"]))
    difference = first_difference(recomputed, summary, METRIC_NAMES)
    if difference is not None:
        raise Refused(f"{name}: metric recomputed from the MCAP differs from the summary: "
                      f"{difference}")


def policy_loader(config: Mapping[str, Any]) -> Any:
    """How to load a run's saved policy: an own loop's (``run.json`` says so) from its
    TorchScript file (:func:`benchmarks.torch_policy.load`), which needs none of the loop's
    code; any other run's with its algorithm's ``load`` (a plugin's is imported here)."""
    if is_own_loop(config):
        from benchmarks import torch_policy

        return torch_policy.load
    return get_algorithm(RunSpec.from_dict(config["spec"]).algorithm).load


ONNX_ROLE = "onnx"
"""The file role of a seed's ``policy.onnx``."""
ONNX_ABSENT_ROLE = "onnx_absent"
"""The file role of the record of why a seed has no ``policy.onnx``."""


def reevaluation_role(
    root: Path, entry: Mapping[str, Any], seed: Mapping[str, Any], *, onnx: bool
) -> str:
    """Which of the seed's files is re-evaluated: ``"onnx"`` under ``onnx``, or where the
    algorithm is not installed here and the seed has one; else ``"checkpoint"`` (its code).
    Under ``onnx`` a seed without ``policy.onnx`` is refused, with its recorded reason."""
    files = seed["files"]
    if onnx:
        if ONNX_ROLE in files:
            return ONNX_ROLE
        why = "its run wrote none (a run made before policy.onnx, or a tabular policy)"
        if ONNX_ABSENT_ROLE in files:
            record = json.loads((root / files[ONNX_ABSENT_ROLE]["path"]).read_text("utf-8"))
            why = f"its run says: {record.get('reason')}"
        raise Refused(f"{_run_name(entry, seed)}: no policy.onnx to re-evaluate with --onnx; "
                      f"{why}")
    config = seed["config"]
    if ONNX_ROLE in files and not is_own_loop(config) and (
        not is_installed(RunSpec.from_dict(config["spec"]).algorithm)
        or missing_plugin(config) is not None  # a plugin absent, or at another version
    ):
        return ONNX_ROLE
    return "checkpoint"


ONNX_REPLAYED = "onnx replayed"
"""What :func:`check_reevaluation` returns for a ``policy.onnx`` checked by its replay."""


def replay_onnx(root: Path, seed: Mapping[str, Any]) -> tuple[int, float, str | None] | None:
    """:func:`benchmarks.onnx_replay.replay` of the seed's ``policy.onnx`` on its log, for a
    Box action space; None for another (its closed-loop re-evaluation is exact)."""
    import gymnasium as gym

    from benchmarks.onnx_replay import replay
    from benchmarks.run import make_task

    task = make_task(RunSpec.from_dict(seed["config"]["spec"]))
    if not isinstance(task.action_space, gym.spaces.Box):
        return None
    files = seed["files"]
    try:
        return replay(root / files[ONNX_ROLE]["path"], root / files["mcap"]["path"],
                      task.action_space, task=task,
                      eval_seeds=seed["config"]["seeding"]["eval_seeds"])  # fmt: skip
    finally:
        task.close()


def reevaluate(
    root: Path, seed: Mapping[str, Any], scratch: Path, role: str = "checkpoint"
) -> dict[str, Any]:
    """Evaluation metrics of the saved policy (the seed's file ``role``: its checkpoint,
    loaded by :func:`policy_loader`, or its ``policy.onnx``, run with onnxruntime alone),
    re-run on the recorded evaluation seeds.

    Mirrors the evaluation phase of :func:`benchmarks.run.execute_run`: a fresh task, its
    action space seeded with the first evaluation seed, one episode per seed, recorded to a
    scratch MCAP that :func:`summarize` reads.
    """
    from benchmarks.recorder import Recorder, RecordingWrapper, obs_dim
    from benchmarks.run import evaluate, make_task

    config = seed["config"]
    spec = RunSpec.from_dict(config["spec"])
    seeds = [int(s) for s in config["seeding"]["eval_seeds"]]
    if role == ONNX_ROLE:
        from benchmarks import onnx_policy

        load = onnx_policy.load
    else:
        load = policy_loader(config)
    epsilon_risk = float(seed["summary"]["epsilon_risk"])
    task = make_task(spec)
    task.action_space.seed(seeds[0] if seeds else spec.seed)
    mcap = scratch / f"reeval-{spec.seed}.mcap"
    with Recorder(
        mcap,
        record_obs=bool(config["task"]["record_obs"]),
        obs_dim=obs_dim(task.observation_space),
        epsilon_risk=epsilon_risk,
    ) as recorder:
        env = RecordingWrapper(task, recorder, "eval")
        policy = load(root / seed["files"][role]["path"], task)
        evaluate(policy, env, seeds)
        env.close()
    return summarize(mcap, epsilon_risk=epsilon_risk)


def _one_thread() -> None:
    """Worker initializer: one thread per numeric library (unless the user set a number),
    as each run of a suite gets on two cores; more threads only contend for the cores."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))


def worker_process() -> ProcessPoolExecutor:
    """One spawned worker process for re-evaluations, with :func:`_one_thread`; it lives for
    the whole verification, so the numeric libraries are imported once. It starts at its
    first ``submit``, under the environment of that moment (:class:`ReevaluationWorkers`)."""
    return ProcessPoolExecutor(
        max_workers=1, mp_context=multiprocessing.get_context("spawn"), initializer=_one_thread
    )


class ReevaluationWorkers:
    """One :func:`worker_process` per numeric regime a submission's runs recorded, each
    started under that regime (:mod:`benchmarks.numeric_regime`): a policy is re-evaluated
    on the code paths it was evaluated on. A context manager: the workers end with it."""

    def __init__(self) -> None:
        self._workers: dict[int | None, ProcessPoolExecutor] = {}

    def __enter__(self) -> ReevaluationWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        for worker in self._workers.values():
            worker.shutdown()

    def submit(self, regime: int | None, function: Any, *args: Any) -> Any:
        """``function(*args)`` in the worker of ``regime``; returns its result."""
        worker = self._workers.get(regime)
        if worker is None:
            worker = self._workers[regime] = worker_process()
        with numeric_regime.applied(regime):  # the worker process starts at its first submit
            future = worker.submit(function, *args)
        return future.result()


def check_reevaluation(
    root: Path,
    entry: Mapping[str, Any],
    seed: Mapping[str, Any],
    scratch: Path,
    workers: ReevaluationWorkers,
    *,
    onnx: bool = False,
) -> str:
    """Refuse when the re-evaluated policy (in the worker of the run's recorded numeric
    regime; its checkpoint or its ``policy.onnx``, :func:`reevaluation_role`) does not give
    the summary's evaluation metrics; returns the role re-evaluated."""
    regime = numeric_regime.recorded_regime(seed["config"])
    role = reevaluation_role(root, entry, seed, onnx=onnx)
    what = "policy.onnx" if role == ONNX_ROLE else "saved policy"
    try:
        found = workers.submit(regime, reevaluate, root, dict(seed), scratch, role)
    except UserError:
        raise
    except Exception as exc:  # a checkpoint the algorithm cannot load is the entry's fault
        raise Refused(
            f"{_run_name(entry, seed)}: cannot re-evaluate the {what}: "
            f"{type(exc).__name__}: {_one_line(str(exc))}"
        ) from exc
    difference = first_difference(found, seed["summary"], EVAL_METRICS)
    if difference is None:
        return role
    replayed = workers.submit(regime, replay_onnx, root, dict(seed)) if role == ONNX_ROLE else None
    if replayed is not None and replayed[2] is None:
        return ONNX_REPLAYED
    replay_note = (f"; replayed on the recorded evaluation: {replayed[2]}"
                   if replayed is not None else "")  # fmt: skip
    raise Refused(
        f"{_run_name(entry, seed)}: re-evaluating the {what} gives {difference} "
        f"(re-evaluated != recorded){replay_note}"
    )


# -- 4: re-execution --------------------------------------------------------------------------


@dataclass(frozen=True)
class Reruns:
    """What :func:`check_reruns` found: the runs it matched, by the check made."""

    byte_identical: tuple[str, ...]
    """Runs whose rerun wrote the submission's ``steps.mcap`` byte for byte (and summary)."""
    summary_only: tuple[str, ...]
    """Runs recorded in a log format with wall-clock message times (before format 2): their
    rerun's summary matched; their logs cannot be the same bytes."""
    version_warnings: tuple[str, ...]
    """Recorded package versions that differ from this installation's, deduplicated."""

    def notes(self) -> list[str]:
        """Lines for the verdict, one per kind of check made."""
        notes = []
        if self.byte_identical:
            notes.append("rerun matched, steps.mcap sha256 and summary: "
                         + ", ".join(self.byte_identical))
        if self.summary_only:
            notes.append("rerun matched, summary only (log format 1, wall-clock message "
                         "times): " + ", ".join(self.summary_only))
        return notes


def check_reruns(
    entries: Sequence[Mapping[str, Any]], scratch: Path, *, workers: int = 1
) -> Reruns:
    """Re-execute each entry's lowest seed from its recorded config, up to ``workers`` at
    once; refuse the first entry (in order) whose summary differs, or whose ``steps.mcap``
    differs when its log format is one a rerun reproduces byte for byte
    (:data:`~benchmarks.topics.DETERMINISTIC_FORMATS`, recorded as ``log_format`` in
    ``run.json``).

    The reruns go through the suite's own :class:`~benchmarks.executors.LocalExecutor`, each
    under the numeric regime its ``run.json`` recorded (none for the runs made before regimes)
    and in a fresh process, as a suite's runs do, so nothing this process has imported or seeded
    (an earlier rerun, a re-evaluation) can change it; running several side by side gives the
    same summaries as one after another; they show the suite's progress bars; and Ctrl-C or
    SIGTERM stops them.
    """
    firsts = [min(entry["seeds"], key=lambda s: s["seed"]) for entry in entries]
    for entry, seed in zip(entries, firsts, strict=True):
        missing = missing_plugin(seed["config"])
        if missing is not None:
            raise Refused(f"{_run_name(entry, seed)}: a rerun needs the algorithm's code: "
                          f"{missing}, then verify --rerun again (nothing is installed for you)")
        if is_own_loop(seed["config"]):
            source = seed["config"]["algorithm_source"]
            code = "@".join(str(source[k]) for k in ("code_url", "code_commit") if source.get(k))
            raise Refused(
                f"{_run_name(entry, seed)}: an own training loop's run cannot be re-run here "
                f"(its code: {code or 'not recorded'}); verify it without --rerun"
            )
    specs = [RunSpec.from_dict(seed["config"]["spec"]) for seed in firsts]
    keys = [run_key(spec) for spec in specs]
    for entry, seed, key in zip(entries, firsts, keys, strict=True):
        if keys.count(key) > 1:
            raise Refused(f"{_run_name(entry, seed)}: another entry's recorded config names "
                          f"the same run folder {key}")
    regimes = [numeric_regime.recorded_regime(seed["config"]) for seed in firsts]
    outcomes = []
    with SuiteProgress(specs) as display:
        for regime in dict.fromkeys(regimes):  # each under the regime its run recorded
            group = [spec for spec, r in zip(specs, regimes, strict=True) if r == regime]
            executor = LocalExecutor(workers, regime=regime)
            outcomes += executor.run(group, scratch / "reruns", display)
    by_key = {run_key(outcome.spec): outcome for outcome in outcomes}
    identical, summary_only, warnings = [], [], []
    for entry, seed, key in zip(entries, firsts, keys, strict=True):
        outcome = by_key[key]
        if outcome.summary is None:
            raise Refused(
                f"{_run_name(entry, seed)}: rerun from the recorded config failed: {outcome.error}"
            )
        _compare_rerun(entry, seed, outcome.summary)
        for difference in version_differences(seed["config"].get("versions") or {}):
            if difference not in warnings:
                warnings.append(difference)
        if str(seed["config"].get("log_format")) in DETERMINISTIC_FORMATS:
            log = outcome.spec.run_dir(scratch / "reruns") / MCAP_NAME
            if sha256_file(log) != seed["files"]["mcap"]["sha256"]:
                raise _rerun_refused(entry, seed, "wrote another steps.mcap (sha256 mismatch; "
                                     "the summaries match)")
            identical.append(_run_name(entry, seed))
        else:
            summary_only.append(_run_name(entry, seed))
    return Reruns(tuple(identical), tuple(summary_only), tuple(warnings))


def check_workers(workers: int) -> None:
    """UserError unless ``workers`` (reruns at a time) is at least 1."""
    if workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")


def _compare_rerun(
    entry: Mapping[str, Any], seed: Mapping[str, Any], summary: Mapping[str, Any]
) -> None:
    recorded = seed["summary"]
    others = sorted((set(summary) | set(recorded)) - RERUN_IGNORED - set(METRIC_NAMES))
    keys = [*others, *METRIC_NAMES]  # identity first, then the metrics in table order
    difference = first_difference(summary, recorded, keys)
    if difference is not None:
        raise _rerun_refused(entry, seed, f"differs: {difference} (rerun != recorded)")


def _rerun_refused(entry: Mapping[str, Any], seed: Mapping[str, Any], what: str) -> Refused:
    """``<run>: rerun from the recorded config <what>``, and where the run was made before
    numeric regimes on another processor (or recorded none), which: such a run reproduces on
    its processor kind. A run made under a regime names it: its rerun ran under it too."""
    regime = numeric_regime.recorded_regime(seed["config"])
    if regime is not None:
        recorded, here = seed["config"].get("machine"), machine()
        where = ("" if recorded == here else
                 f" (recorded on {describe_machine(recorded or {})}, rerun on "
                 f"{describe_machine(here)})")
        return Refused(f"{_run_name(entry, seed)}: rerun from the recorded config {what}; both "
                       f"ran under numeric regime {regime}{where}")
    hint = machine_difference(seed["config"].get("machine"))
    return Refused(f"{_run_name(entry, seed)}: rerun from the recorded config {what}"
                   + (f"; {hint}" if hint else ""))


# -- one submission, a board ------------------------------------------------------------------


def verify_submission(
    path: Path,
    *,
    rerun: bool = False,
    strict: bool = False,
    logs: Path | str | None = None,
    workers: int = 1,
    onnx: bool = False,
) -> Verdict:
    """Verify one submission file; raises :class:`Refused` (one line) on any mismatch.
    ``logs``: a logs folder, or a log pack (a file, or an http(s) URL read as a stream into a
    temporary folder, :func:`benchmarks.packs.extract_pack`). ``workers``: how many of its
    reruns execute at once; ``onnx``: re-evaluate every seed from its ``policy.onnx``."""
    submission = admit(path)
    try:
        if logs is None or not is_pack(logs):
            return _verify(path, submission, rerun=rerun, strict=strict,
                           logs=None if logs is None else Path(logs), workers=workers,
                           onnx=onnx)
        check_records(submission)  # before fetching anything
        with tempfile.TemporaryDirectory(prefix="learnsees-pack-") as unpacked:
            unpacked_logs = extract_pack(str(logs), submission, Path(unpacked))
            return _verify(path, submission, rerun=rerun, strict=strict,
                           logs=Path(unpacked_logs), workers=workers,
                           pack_notes=("every file from the log pack, its sha256 checked",),
                           onnx=onnx)
    except UserError as exc:  # also an MCAP that does not open: the logs do not hold up
        raise Refused(f"refused {path}: {_one_line(str(exc))}") from None


def _verify(
    path: Path,
    submission: Mapping[str, Any],
    *,
    rerun: bool,
    strict: bool,
    logs: Path | None,
    workers: int,
    pack_notes: tuple[str, ...] = (),
    onnx: bool = False,
) -> Verdict:
    check_records(submission)
    notes = ["schema and aggregates", *pack_notes]
    root = logs_root(submission, path, logs)
    absent: list[str] = []
    seeds = [(e, s) for e in submission["entries"] for s in e["seeds"]]
    with (
        sigterm_stops_workers(),
        tempfile.TemporaryDirectory(prefix="learnsees-verify-") as scratch_dir,
        ReevaluationWorkers() as workers_by_regime,
    ):
        scratch = Path(scratch_dir)
        checked = from_onnx = replayed = 0
        not_reevaluated: list[str] = []
        for entry, seed in seeds:
            missing = (
                [r["path"] for r in seed["files"].values()]
                if root is None or not root.is_dir()
                else check_hashes(root, entry, seed)
            )
            if missing:
                absent += missing
                continue
            assert root is not None
            check_log_metrics(root, entry, seed)
            unloadable = missing_plugin(seed["config"])
            if unloadable is not None and not onnx and ONNX_ROLE not in seed["files"]:
                # its policy's code is not here, nor a portable policy: nothing to load it
                not_reevaluated.append(f"{_run_name(entry, seed)} ({unloadable})")
                continue
            role = check_reevaluation(root, entry, seed, scratch, workers_by_regime, onnx=onnx)
            checked += 1
            from_onnx += role in (ONNX_ROLE, ONNX_REPLAYED)
            replayed += role == ONNX_REPLAYED
        if absent and strict:
            raise Refused(f"logs absent (--strict): {absent[0]}"
                          + (f" and {len(absent) - 1} more" if len(absent) > 1 else ""))
        if checked:
            onnx_note = (" (from policy.onnx with onnxruntime: "
                         f"{'all' if from_onnx == checked else from_onnx}"
                         + (f"; {replayed} replayed on the recorded evaluation, their Box "
                            "actions within 1e-5" if replayed else "")
                         + ")") if from_onnx else ""
            notes.append(f"{checked} of {len(seeds)} seeds: hashes, metrics from the MCAP, "
                         f"re-evaluated policy{onnx_note}")
        if not_reevaluated:
            notes.append(f"{len(not_reevaluated)} seeds: hashes and metrics from the MCAP; "
                         "policy not re-evaluated, its code is not here: "
                         + not_reevaluated[0] + (" and more" if len(not_reevaluated) > 1 else ""))
        if absent:
            where = root if root is not None else "no logs recorded"
            without = len(seeds) - checked - len(not_reevaluated)
            notes.append(f"logs absent for {without} seeds ({where})")
        warnings: tuple[str, ...] = ()
        if rerun:
            reruns = check_reruns(submission["entries"], scratch, workers=workers)
            notes += reruns.notes()
            if reruns.version_warnings:
                warnings = (
                    f"{submission['id']}: rerun with other package versions than its runs "
                    f"recorded: {'; '.join(reruns.version_warnings)}",
                )
    trust = ("unverified" if absent or not_reevaluated else "reproduced" if rerun
             else "verified")
    return Verdict(path=path, submission_id=submission["id"], trust=trust, notes=tuple(notes),
                   warnings=warnings)


def board_submissions(board: Path) -> list[Path]:
    """The submission files of a board, sorted; UserError when there are none."""
    folder = board / SUBMISSIONS
    paths = sorted(folder.glob("*.json"))
    if not paths:
        raise UserError(f"no submissions in {folder}")
    return paths


def verify_all(
    paths: Sequence[Path],
    *,
    board: Path = DEFAULT_BOARD,
    rerun: bool = False,
    strict: bool = False,
    logs: Path | str | None = None,
    workers: int = 1,
    onnx: bool = False,
) -> tuple[list[Verdict], list[str]]:
    """Verify ``paths`` (all of the board's when empty): the verdicts and the refusals;
    ``onnx``: every seed re-evaluated from its ``policy.onnx``."""
    check_workers(workers)
    targets = list(paths) or board_submissions(board)
    verdicts: list[Verdict] = []
    refusals: list[str] = []
    for path in targets:
        try:
            verdicts.append(
                verify_submission(path, rerun=rerun, strict=strict, logs=logs, workers=workers,
                                  onnx=onnx)
            )
        except Refused as exc:
            refusals.append(str(exc))
    return verdicts, refusals
