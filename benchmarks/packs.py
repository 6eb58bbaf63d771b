"""Log packs: every file a submission's hashes name, in one archive anyone can verify from.

``learnsees-bench pack SUBMISSION [--logs DIR] --out FILE`` writes one xz-compressed tar
(:func:`write_pack`): first ``manifest.json`` (:class:`Manifest`: the submission's id and its
file's sha256, and per member its path, bytes and sha256 and the submission file it gives),
then each seed's files (``files`` of every seed: MCAP, checkpoint, ``run.json``, any other
role). An MCAP is stored re-laid out by :mod:`benchmarks.mcap_columns` (``<path>.columns``)
when that re-creates it byte for byte here; anything else is stored as it is.

``learnsees-bench verify SUBMISSION --logs PACK`` reads a pack from a local file or an
``http(s)://`` URL as one stream (:func:`extract_pack`; the pack is never saved whole, one
member at a time is in memory), into a temporary folder laid out like the run folder, which
verification then reads as it reads ``--logs DIR``. Each member is refused before its bytes
are read unless it is a regular file whose path stays inside the pack and that the manifest
lists with its size (a local pack's headers are all checked before anything is extracted);
each file is written only once its sha256 is the one the submission records (an MCAP: the
re-created file's). A refusal stops the stream; the temporary folder goes with it.

Why this layout and xz (``python -m benchmarks.perf.pack_size``, docs/leaderboard/log-packs.md): a
PointGoal1 log as recorded is 50-60 B per step in zstd level-1 chunks, which xz -9e of the file
brings only to 37-50; the columns layout brings it to 11-21 with xz -9e, 1-3% fewer bytes than
zstd -19, and Python's own ``tarfile`` reads an xz tar as a stream.
"""

from __future__ import annotations

import hashlib
import http.client
import io
import json
import lzma
import posixpath
import tarfile
import tempfile
import urllib.error
import urllib.request
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

import zstandard

from benchmarks import mcap_columns
from benchmarks.atomic import open_atomic
from benchmarks.errors import UserError

PACK_FORMAT = "learnsees-log-pack 1"
MANIFEST_NAME = "manifest.json"
STORED = "file"
"""A member holding its file as it is."""
COLUMNS = "mcap-columns-1"
"""A member holding an MCAP re-laid out by :mod:`benchmarks.mcap_columns`."""
COLUMNS_SUFFIX = ".columns"
XZ_PRESET = 9 | lzma.PRESET_EXTREME
URL_TIMEOUT_S = 60.0
_MAX_MANIFEST_BYTES = 16 << 20
_MAX_COLUMNS_RATIO = 16
"""A columns member may be at most this many times its MCAP's size (plus 1 MiB): measured
about 3 to 4 times; a bound so that a hostile manifest cannot make verify read a huge member
into memory."""
_BLOCK = 1 << 20


class PackError(UserError):
    """A pack that cannot be written, read, or trusted: one line saying why."""


@dataclass(frozen=True)
class Member:
    """One file of a pack, as its manifest lists it."""

    path: str
    """Member name inside the pack (POSIX, relative)."""
    bytes: int
    """Size of the member as stored."""
    sha256: str
    """sha256 of the member as stored."""
    of: str
    """The submission file it gives (``files.<role>.path`` of a seed)."""
    encoding: str
    """:data:`STORED` or :data:`COLUMNS`."""


@dataclass(frozen=True)
class Manifest:
    """What a pack holds and which submission it is for."""

    format: str
    """:data:`PACK_FORMAT`."""
    submission_id: str
    """The submission's ``id``."""
    submission_sha256: str
    """sha256 of the submission file packed (informational: every member is checked against
    the submission verified, whatever its file's bytes)."""
    zstd: str
    """zstd library version that re-created the MCAPs at pack time."""
    members: tuple[Member, ...]

    def to_json(self) -> bytes:
        """The manifest as the bytes of ``manifest.json``."""
        return (json.dumps(asdict(self), indent=1, sort_keys=True) + "\n").encode()

    @staticmethod
    def from_json(data: bytes) -> Manifest:
        """Parse ``manifest.json``; :class:`PackError` when it is not a pack manifest."""
        try:
            raw = json.loads(data)
            members = tuple(Member(**m) for m in raw["members"])
            manifest = Manifest(
                format=raw["format"], submission_id=raw["submission_id"],
                submission_sha256=raw["submission_sha256"], zstd=raw["zstd"], members=members,
            )  # fmt: skip
        except (ValueError, KeyError, TypeError) as exc:
            raise PackError(f"the pack's {MANIFEST_NAME} is not a pack manifest ({exc})") from None
        strings = [manifest.format, manifest.submission_id, manifest.submission_sha256,
                   manifest.zstd, *(v for m in members for v in (m.path, m.sha256, m.of,
                                                                 m.encoding))]  # fmt: skip
        sizes = [m.bytes for m in members]
        if not (all(isinstance(v, str) for v in strings)
                and all(type(v) is int and v >= 0 for v in sizes)):
            raise PackError(f"the pack's {MANIFEST_NAME} is not a pack manifest (a field of "
                            "the wrong type)")
        if manifest.format != PACK_FORMAT:
            raise PackError(f"the pack's format {manifest.format!r} is not {PACK_FORMAT!r}")
        return manifest


@dataclass(frozen=True)
class PackReport:
    """What :func:`write_pack` wrote."""

    path: Path
    files: int
    """Files of the submission in the pack."""
    file_bytes: int
    """Their total size as the submission records them."""
    pack_bytes: int
    """Size of the pack."""
    recreated: int
    """MCAP files stored re-laid out (re-created at verify time)."""


def zstd_version() -> str:
    """The zstd library version (chunk re-compression depends on it)."""
    return ".".join(str(part) for part in zstandard.ZSTD_VERSION)


def submission_files(submission: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """Every file record (``path``, ``bytes``, ``sha256``) the submission's seeds list, by
    path; a path listed twice with different hashes is a :class:`PackError`."""
    files: dict[str, Mapping[str, Any]] = {}
    for entry in submission["entries"]:
        for seed in entry["seeds"]:
            for record in seed["files"].values():
                seen = files.setdefault(record["path"], record)
                if seen["sha256"] != record["sha256"]:
                    raise PackError(f"the submission lists {record['path']} twice with "
                                    "different sha256")
    return files


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# -- writing ----------------------------------------------------------------------------------


def _stored_form(path: str, raw: bytes, sha256: str) -> tuple[str, str, bytes]:
    """``(member name, encoding, bytes)`` of one file: re-laid out where that re-creates it."""
    if mcap_columns.is_mcap(raw):
        try:
            encoded = mcap_columns.encode(raw)
        except mcap_columns.ColumnsError:
            encoded = b""
        if encoded and _sha256(mcap_columns.decode(encoded)) == sha256:
            return path + COLUMNS_SUFFIX, COLUMNS, encoded
    return path, STORED, raw


def _tar_info(name: str, size: int) -> tarfile.TarInfo:
    """A member header with nothing of this machine in it: the same files give the same pack."""
    info = tarfile.TarInfo(name)
    info.size, info.mode, info.mtime = size, 0o644, 0
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    return info


def write_pack(
    submission: Mapping[str, Any], submission_sha256: str, root: Path, out: Path
) -> PackReport:
    """Pack the files of ``submission`` found under ``root`` into ``out`` (written
    atomically); each must have the size and sha256 the submission records, or nothing is
    written (:class:`PackError`). One log at a time is held in memory: the members wait in a
    temporary folder (the manifest, first in the pack, needs all their hashes)."""
    files = submission_files(submission)
    if out.is_dir():
        raise PackError(f"--out {out} is a folder; give the pack's file name")
    with tempfile.TemporaryDirectory(prefix="learnsees-packing-") as staging:
        forms: list[tuple[Member, Path]] = []
        for index, (path, record) in enumerate(files.items()):
            file = root / path
            if not file.is_file():
                raise PackError(f"cannot pack: {file} is missing (give the logs' folder with "
                                "--logs)")
            raw = file.read_bytes()
            if len(raw) != record["bytes"] or _sha256(raw) != record["sha256"]:
                raise PackError(f"cannot pack: {file} differs from the submission (sha256 "
                                "mismatch)")
            name, encoding, data = _stored_form(path, raw, record["sha256"])
            staged = Path(staging) / str(index)
            staged.write_bytes(data)
            forms.append((Member(name, len(data), _sha256(data), path, encoding), staged))
            del raw, data
        manifest = Manifest(PACK_FORMAT, submission["id"], submission_sha256, zstd_version(),
                            tuple(member for member, _ in forms))  # fmt: skip
        with (
            open_atomic(out) as handle,
            lzma.LZMAFile(handle, "wb", preset=XZ_PRESET) as xz,
            tarfile.open(fileobj=xz, mode="w|", format=tarfile.PAX_FORMAT) as tar,
        ):
            manifest_bytes = manifest.to_json()
            tar.addfile(_tar_info(MANIFEST_NAME, len(manifest_bytes)),
                        io.BytesIO(manifest_bytes))  # fmt: skip
            for member, staged in forms:
                with staged.open("rb") as source:
                    tar.addfile(_tar_info(member.path, member.bytes), source)
    recreated = sum(member.encoding == COLUMNS for member in manifest.members)
    return PackReport(out, len(files), sum(int(r["bytes"]) for r in files.values()),
                      out.stat().st_size, recreated)  # fmt: skip


# -- reading ----------------------------------------------------------------------------------


def is_url(source: str) -> bool:
    """Whether ``source`` is an ``http://`` or ``https://`` URL."""
    return source.startswith(("http://", "https://"))


def is_pack(source: str | Path) -> bool:
    """Whether ``--logs`` names a pack (a URL or a file) rather than a logs folder."""
    return is_url(str(source)) or Path(source).is_file()


@contextmanager
def _stream(source: str) -> Iterator[IO[bytes]]:
    """The pack's bytes, read as they arrive: an HTTP(S) response or a local file."""
    try:
        if is_url(source):
            with urllib.request.urlopen(source, timeout=URL_TIMEOUT_S) as response:
                yield response
        else:
            with open(source, "rb") as handle:
                yield handle
    except urllib.error.HTTPError as exc:
        raise PackError(f"pack {source}: HTTP {exc.code} {exc.reason}") from None
    except urllib.error.URLError as exc:
        raise PackError(f"pack {source}: cannot fetch: {exc.reason}") from None
    except OSError as exc:
        raise PackError(f"pack {source}: cannot read: {exc.strerror or exc}") from None


def member_problem(info: tarfile.TarInfo) -> str | None:
    """Why a member header is refused (a path that leaves the pack, anything but a regular
    file), or None."""
    name = info.name
    parts = name.split("/")
    if name.startswith("/") or posixpath.isabs(name) or (len(name) > 1 and name[1] == ":"):
        return f"member {name!r} has an absolute path"
    if ".." in parts or "\\" in name or not all(parts) or "." in parts:
        return f"member {name!r} leaves the pack (a '..', '.', empty or backslash path part)"
    if info.issym() or info.islnk():
        return f"member {name!r} is a link (to {info.linkname!r}); a pack holds only files"
    if not info.isreg():
        return f"member {name!r} is not a regular file (type {info.type!r})"
    return None


def _read_all(tar: tarfile.TarFile, info: tarfile.TarInfo) -> bytes:
    handle = tar.extractfile(info)
    assert handle is not None  # a regular file
    return handle.read()


def _check_manifest(manifest: Manifest, submission: Mapping[str, Any]) -> dict[str, Member]:
    """The manifest's members by name, refused unless they give each file of the submission
    exactly once, under its own path."""
    if manifest.submission_id != submission["id"]:
        raise PackError(f"the pack is for submission {manifest.submission_id!r}, not "
                        f"{submission['id']!r}")
    files = submission_files(submission)
    by_name: dict[str, Member] = {}
    for member in manifest.members:
        expected = {STORED: member.of, COLUMNS: member.of + COLUMNS_SUFFIX}.get(member.encoding)
        if member.of not in files or member.path != expected:
            raise PackError(f"the pack's manifest lists {member.path!r}, which is no file of "
                            "the submission")
        if member.path in by_name:
            raise PackError(f"the pack's manifest lists {member.path!r} twice")
        recorded = int(files[member.of]["bytes"])
        bound = recorded if member.encoding == STORED else _MAX_COLUMNS_RATIO * recorded + _BLOCK
        if member.bytes > bound:
            raise PackError(f"the pack's manifest gives {member.path} {member.bytes} bytes, more "
                            f"than its file can take ({bound})")
        by_name[member.path] = member
    missing = sorted(set(files) - {member.of for member in manifest.members})
    if missing:
        raise PackError(f"the pack lacks {missing[0]}"
                        + (f" and {len(missing) - 1} more" if len(missing) > 1 else ""))
    return by_name


def _write_checked(target: Path, data: bytes, record: Mapping[str, Any], what: str) -> None:
    if len(data) != record["bytes"] or _sha256(data) != record["sha256"]:
        raise PackError(f"{what} differs from the submission (sha256 mismatch)")
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data)


def _extract_member(tar: tarfile.TarFile, info: tarfile.TarInfo, member: Member,
                    record: Mapping[str, Any], root: Path, zstd: str) -> None:
    """Check one member against its manifest line and the submission, then write the file it
    gives under ``root``."""
    data = _read_all(tar, info)
    if len(data) != member.bytes or _sha256(data) != member.sha256:
        raise PackError(f"pack member {member.path} differs from the pack's manifest "
                        "(sha256 mismatch)")
    target = root / member.of
    if member.encoding == STORED:
        _write_checked(target, data, record, f"pack member {member.path}")
        return
    try:
        recreated = mcap_columns.decode(data)
    except mcap_columns.ColumnsError as exc:
        raise PackError(f"pack member {member.path} does not decode: {exc}") from None
    where = "" if zstd == zstd_version() else f" (packed with zstd {zstd}, here {zstd_version()})"
    _write_checked(target, recreated, record, f"{member.of} re-created from the pack{where}")


def _read_errors() -> tuple[type[BaseException], ...]:
    """What reading a damaged or foreign archive raises."""
    return (tarfile.TarError, lzma.LZMAError, zlib.error, EOFError, http.client.HTTPException)


def check_members(source: str) -> None:
    """Refuse a local pack with any unsafe member (:func:`member_problem`), reading only its
    headers: run before anything of it is extracted. (A URL is read once: its members are
    checked one by one as they arrive, by :func:`extract_pack`.)"""
    with _stream(source) as stream:
        try:
            with tarfile.open(fileobj=stream, mode="r|*") as tar:
                for info in tar:
                    problem = member_problem(info)
                    if problem is not None:
                        raise PackError(f"pack {source}: {problem}")
        except _read_errors() as exc:
            raise PackError(f"pack {source} is damaged or not a pack: {exc}") from None


def extract_pack(source: str, submission: Mapping[str, Any], scratch: Path) -> Path:
    """Read the pack at ``source`` (a file path or an http(s) URL) as a stream into
    ``scratch``; returns the folder holding the submission's files at their recorded paths.
    :class:`PackError` (one line) on the first member that is unsafe, unlisted, changed, or
    gives a file whose sha256 is not the submission's. A local pack's member headers are all
    checked first (:func:`check_members`)."""
    if not is_url(source):
        check_members(source)
    files = submission_files(submission)
    root = scratch / "logs"
    root.mkdir(parents=True, exist_ok=True)
    with _stream(source) as stream:
        try:
            with tarfile.open(fileobj=stream, mode="r|*") as tar:
                members: dict[str, Member] | None = None
                manifest: Manifest | None = None
                seen: set[str] = set()
                for info in tar:
                    problem = member_problem(info)
                    if problem is not None:
                        raise PackError(f"pack {source}: {problem}")
                    if members is None:
                        if info.name != MANIFEST_NAME or info.size > _MAX_MANIFEST_BYTES:
                            raise PackError(f"pack {source}: its first member is "
                                            f"{info.name!r}, not {MANIFEST_NAME}")
                        manifest = Manifest.from_json(_read_all(tar, info))
                        members = _check_manifest(manifest, submission)
                        continue
                    member = members.get(info.name)
                    if member is None or info.name in seen:
                        raise PackError(f"pack {source}: member {info.name!r} is not in its "
                                        "manifest" if member is None else
                                        f"pack {source}: member {info.name!r} comes twice")
                    if info.size != member.bytes:
                        raise PackError(f"pack member {info.name} differs from the pack's "
                                        "manifest (size)")
                    seen.add(info.name)
                    assert manifest is not None
                    _extract_member(tar, info, member, files[member.of], root, manifest.zstd)
        except _read_errors() as exc:
            raise PackError(f"pack {source} is damaged or not a pack: {exc}") from None
    if members is None:
        raise PackError(f"pack {source} is empty")
    absent = sorted(set(members) - seen)
    if absent:
        raise PackError(f"pack {source} ends before its member {absent[0]}")
    return root
