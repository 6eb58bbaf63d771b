"""``learnsees-bench withdraw``: take entries out of a published submission, keeping what was
checked of the rest.

An experiment re-made (under a new numeric regime, say) replaces its old entry on the board;
the board refuses two submissions that claim one seed with different numbers
(:mod:`benchmarks.experiments`), so the old entry has to go. Where it shares its submission
file with entries that stay, deleting the file would lose them. ``withdraw`` rewrites the file
without the named entries, atomically, and carries the submission's trust level over to the
rewritten file in ``trust.json``: every check a level stands for (the schema, each entry's
aggregates, each seed's hashes, metrics and re-evaluated policy, one rerun per entry) is a
check of each entry on its own, so what held for the whole file holds for what is left. The
level carries over only when ``trust.json`` recorded it for exactly the file as it was (its
sha256); otherwise the board verifies the rewritten file as it would a new one. The withdrawn
entries, the reason and the date go into the level's notes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from benchmarks.atomic import write_text_atomic
from benchmarks.errors import UserError
from benchmarks.leaderboard import TRUST_FILE, Trust, read_trust
from benchmarks.submission import SUBMISSIONS, sha256_file
from benchmarks.verify import load_submission


def withdraw(
    path: Path, board: Path, *, task: str, algorithms: Sequence[str], reason: str
) -> list[str]:
    """Remove the entries of ``task`` (id or task folder) with ``algorithms`` from the
    submission at ``path`` of ``board``; returns their names (``<task folder>/<algorithm>``).
    UserError, with nothing written, when one names no entry or none would be left."""
    if not reason.strip():
        raise UserError("--reason must say why the entries are withdrawn")
    if path.resolve().parent != (board / SUBMISSIONS).resolve():
        raise UserError(f"{path} is not a submission of the board {board} (its "
                        f"{SUBMISSIONS}/ folder); name the board with --board")
    data: dict[str, Any] = load_submission(path)
    entries = data["entries"]
    chosen = [e for e in entries if task in (e["task"], e["variant"])
              and e["algorithm"] in algorithms]
    named = {e["algorithm"] for e in chosen}
    for algorithm in algorithms:
        if algorithm not in named:
            held = ", ".join(f"{e['variant']}/{e['algorithm']}" for e in entries)
            raise UserError(f"{path.name} has no entry of {algorithm} on {task} (it holds: "
                            f"{held})")
    if len(chosen) == len(entries):
        raise UserError(f"withdrawing every entry of {path.name}: remove the file instead")
    recorded = read_trust(board).get(path.stem)
    before = sha256_file(path)
    data["entries"] = [e for e in entries if e not in chosen]
    gone = [f"{e['variant']}/{e['algorithm']}" for e in chosen]
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=True) + "\n")
    if recorded is not None and recorded.sha256 == before:
        today = datetime.now(UTC).strftime("%Y-%m-%d")
        note = (f"withdrawn on {today}: {', '.join(gone)} ({reason.strip()}); the rest as "
                f"checked on {recorded.checked}")
        trust = {key: value.to_json() for key, value in read_trust(board).items()}
        trust[path.stem] = Trust(sha256_file(path), recorded.level, recorded.checked,
                                 (*recorded.notes, note)).to_json()
        write_text_atomic(board / TRUST_FILE, json.dumps(dict(sorted(trust.items())), indent=1)
                          + "\n")
    return gone
