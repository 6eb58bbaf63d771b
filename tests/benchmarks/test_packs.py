"""Log packs: a small suite run, submitted, packed, and verified from the pack (a file and a
URL on 127.0.0.1); damaged and unsafe packs refused in one line with exit status 2.

Every file is real: the suite runs through the command line, the packs are written by
``learnsees-bench pack``, the unsafe ones are built with :mod:`tarfile` around the genuine
manifest. Nothing is written outside the test's temporary folders (the verifier's own temporary
folders are gone afterwards).
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import lzma
import random
import shutil
import tarfile
import tempfile
import threading
from collections.abc import Iterator
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import ClassVar

import pytest
from typer.testing import CliRunner, Result

from benchmarks import mcap_columns
from benchmarks.cli import app
from benchmarks.mcap_stream import ChunkedMcapWriter
from benchmarks.packs import (
    COLUMNS,
    MANIFEST_NAME,
    STORED,
    Manifest,
    extract_pack,
    write_pack,
)
from benchmarks.submission import SCHEMA_PATH, schema_error

ROOT = Path(__file__).resolve().parents[2]

SUITE = """
name = "pack-test"
seeds = [0, 1]
eval_episodes = 3

[[runs]]
task = "learnsees/CostCartPole-v0"
algorithms = ["random"]
train_steps = 300
"""

PACK_URL = "https://example.org/releases/pack-test.tar.xz"


def invoke(*args: object) -> Result:
    """The command line, in this process."""
    return CliRunner().invoke(app, [str(a) for a in args])


def refusal(result: Result) -> str:
    """The one ``error:`` line of a command that exited with status 2."""
    assert result.exit_code == 2, (result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def verifier_temporaries() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("learnsees-pack-*")}


@pytest.fixture(scope="module")
def packed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The suite run, submitted with its pack's URL, and packed."""
    base = tmp_path_factory.mktemp("packs")
    (base / "suite.toml").write_text(SUITE)
    runs = base / "runs"
    ran = invoke("run", base / "suite.toml", "--out", runs)
    assert ran.exit_code == 0, ran.stderr
    board = base / "board"
    submitted = invoke("submit", runs, "--name", "Pack test", "--board", board,
                       "--pack-url", PACK_URL)  # fmt: skip
    assert submitted.exit_code == 0, submitted.stderr
    (submission,) = sorted((board / "submissions").glob("*.json"))
    pack = base / "out" / "pack-test.tar.xz"
    result = invoke("pack", submission, "--out", pack)
    assert result.exit_code == 0, result.stderr
    assert "packed 6 files" in result.stdout and "2 MCAP re-created from columns" in result.stdout
    return {"base": base, "runs": runs, "board": board, "submission": submission, "pack": pack}


def members(pack: Path) -> list[tuple[tarfile.TarInfo, bytes]]:
    with tarfile.open(pack, "r:xz") as tar:
        return [(info, tar.extractfile(info).read()) for info in tar]  # type: ignore[union-attr]


def write_tar(path: Path, entries: list[tuple[tarfile.TarInfo, bytes]]) -> Path:
    with tarfile.open(path, "w:xz") as tar:
        for info, data in entries:
            tar.addfile(info, io.BytesIO(data) if info.isreg() else None)
    return path


# -- the layout -------------------------------------------------------------------------------


def test_the_columns_layout_recreates_a_recorded_log_byte_for_byte(packed):
    for log in sorted(packed["runs"].rglob("steps.mcap")):
        raw = log.read_bytes()
        encoded = mcap_columns.encode(raw)
        assert mcap_columns.decode(encoded) == raw
        skeleton = mcap_columns.streams(encoded)[0][2]
        assert raw[9:] not in skeleton  # the chunks were re-laid out, not kept as they are
        assert len(lzma.compress(encoded)) < len(lzma.compress(raw))


def test_a_chunk_it_cannot_recreate_is_kept_as_it_is(tmp_path):
    """Compressed at another level than the recorder's, a chunk stays as its bytes, and the
    file still comes back byte for byte."""
    path = tmp_path / "other-level.mcap"
    with ChunkedMcapWriter(path, chunk_size=256, compression_level=7) as writer:
        schema = writer.register_schema("s", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema, {})
        for step in range(200):
            writer.add_message(channel, step * 1000, json.dumps({"step": step}).encode())
    raw = path.read_bytes()
    encoded = mcap_columns.encode(raw)
    assert mcap_columns.decode(encoded) == raw
    assert raw[9:-8] in encoded  # kept whole: nothing to re-create


def test_numbers_of_every_spelling_come_back_as_they_were(tmp_path):
    """Floats stored as bytes, integers and other spellings as text, digits inside strings
    untouched: the re-created file is the same bytes, and its chunks were re-laid out."""
    path = tmp_path / "numbers.mcap"
    rng = random.Random(0)
    with ChunkedMcapWriter(path, chunk_size=4096) as writer:
        schema = writer.register_schema("s", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema, {})
        for step in range(2000):
            data = (f'{{"step":{step},"r":{rng.uniform(-1, 1)!r},"a":[1.0,-1.0],'
                    f'"odd":[1e-5,-0.0,1.5e300,{step}.50,-7],"s":"seed-{step % 3} 2.5",'
                    f'"n":null}}')
            writer.add_message(channel, step * 1000, data.encode())
    raw = path.read_bytes()
    encoded = mcap_columns.encode(raw)
    assert mcap_columns.decode(encoded) == raw
    assert any(part for name, ch, part in mcap_columns.streams(encoded)
               if ch == channel and name.endswith("byte 0"))  # the rewards, as bytes


# -- packing ----------------------------------------------------------------------------------


def test_a_pack_holds_every_file_the_submission_hashes_name_and_a_manifest(packed):
    submission = json.loads(packed["submission"].read_text())
    assert submission["logs_pack_url"] == PACK_URL
    assert schema_error(submission) is None
    entries = members(packed["pack"])
    assert entries[0][0].name == MANIFEST_NAME
    manifest = Manifest.from_json(entries[0][1])
    assert manifest.submission_id == submission["id"]
    assert manifest.submission_sha256 == hashlib.sha256(
        packed["submission"].read_bytes()).hexdigest()
    stored = {info.name: data for info, data in entries[1:]}
    records = {record["path"]: record for entry in submission["entries"]
               for seed in entry["seeds"] for record in seed["files"].values()}  # fmt: skip
    assert {member.of for member in manifest.members} == set(records)
    for member in manifest.members:
        data = stored[member.path]
        assert (len(data), hashlib.sha256(data).hexdigest()) == (member.bytes, member.sha256)
        assert member.encoding == (COLUMNS if member.of.endswith(".mcap") else STORED)
        original = mcap_columns.decode(data) if member.encoding == COLUMNS else data
        assert hashlib.sha256(original).hexdigest() == records[member.of]["sha256"]
    for info, _ in entries:
        assert (info.mtime, info.uid, info.uname, info.mode) == (0, 0, "", 0o644)
    assert [p.name for p in packed["pack"].parent.iterdir()] == [packed["pack"].name]


def test_packing_again_gives_the_same_bytes(packed, tmp_path):
    again = tmp_path / "again.tar.xz"
    assert invoke("pack", packed["submission"], "--out", again).exit_code == 0
    assert again.read_bytes() == packed["pack"].read_bytes()


def test_bad_input_to_pack_is_refused_in_one_line_and_writes_nothing(packed, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(packed["runs"], runs)
    (log,) = sorted(runs.glob("*/random/seed-1/steps.mcap"))
    out = tmp_path / "out" / "pack.tar.xz"
    log.write_bytes(log.read_bytes()[:-1] + b"\x00")
    changed = refusal(invoke("pack", packed["submission"], "--logs", runs, "--out", out))
    assert "steps.mcap differs from the submission (sha256 mismatch)" in changed
    log.unlink()
    missing = refusal(invoke("pack", packed["submission"], "--logs", runs, "--out", out))
    assert "steps.mcap is missing" in missing
    folder = refusal(invoke("pack", packed["submission"], "--out", tmp_path))
    assert "is a folder" in folder
    assert "no such submission" in refusal(invoke("pack", tmp_path / "x.json", "--out", out))
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_a_file_role_the_schema_does_not_name_yet_is_packed_and_extracted(packed, tmp_path):
    """A seed's ``files`` may list more roles than today's three (e.g. a ``policy.onnx``):
    the pack carries every one, and extracting it gives the file back, checked."""
    runs = tmp_path / "runs"
    shutil.copytree(packed["runs"], runs)
    submission = json.loads(packed["submission"].read_text())
    seed = submission["entries"][0]["seeds"][0]
    onnx = runs / seed["folder"] / "policy.onnx"
    onnx.write_bytes(bytes(range(256)) * 4)
    seed["files"]["onnx"] = {"path": f"{seed['folder']}/policy.onnx", "bytes": 1024,
                             "sha256": hashlib.sha256(onnx.read_bytes()).hexdigest()}
    report = write_pack(submission, "0" * 64, runs, tmp_path / "pack.tar.xz")
    assert report.files == 7
    root = extract_pack(str(report.path), submission, tmp_path / "scratch")
    assert (root / seed["folder"] / "policy.onnx").read_bytes() == onnx.read_bytes()
    assert sorted(p.name for p in (root / seed["folder"]).iterdir()) == [
        "policy.json", "policy.onnx", "run.json", "steps.mcap"]


# -- verifying from a pack ----------------------------------------------------------------------


def test_verify_strict_passes_from_a_local_pack(packed):
    before = verifier_temporaries()
    result = invoke("verify", packed["submission"], "--logs", packed["pack"], "--strict")
    assert result.exit_code == 0, result.stderr
    assert ": verified (" in result.stdout and "every file from the log pack" in result.stdout
    assert "2 of 2 seeds: hashes, metrics from the MCAP" in result.stdout
    assert verifier_temporaries() <= before


class _Quiet(SimpleHTTPRequestHandler):
    """Serves files; records each request's path instead of printing it."""

    requests: ClassVar[list[str]] = []

    def log_message(self, format: str, *args: object) -> None:
        self.requests.append(self.path)


@pytest.fixture
def served(packed) -> Iterator[str]:
    """An HTTP server on 127.0.0.1 (a free port) serving the pack's folder, for this test."""
    handler = functools.partial(_Quiet, directory=str(packed["pack"].parent))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.timeout = 10
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


def test_verify_strict_passes_from_a_pack_served_over_http(packed, served):
    _Quiet.requests.clear()
    url = f"{served}/{packed['pack'].name}"
    result = invoke("verify", packed["submission"], "--logs", url, "--strict")
    assert result.exit_code == 0, result.stderr
    assert ": verified (" in result.stdout and "every file from the log pack" in result.stdout
    assert _Quiet.requests == [f"/{packed['pack'].name}"]
    absent = refusal(invoke("verify", packed["submission"], "--logs", f"{served}/none.tar.xz"))
    assert "HTTP 404" in absent


def flipped(pack: Path, where: float, out: Path) -> Path:
    raw = bytearray(pack.read_bytes())
    raw[int(len(raw) * where)] ^= 0x01
    out.write_bytes(bytes(raw))
    return out


@pytest.mark.parametrize("where", [0.05, 0.5, 0.95])
def test_a_pack_with_one_flipped_byte_is_refused_in_one_line(packed, tmp_path, where):
    bad = flipped(packed["pack"], where, tmp_path / "flipped.tar.xz")
    before = verifier_temporaries()
    line = refusal(invoke("verify", packed["submission"], "--logs", bad, "--strict"))
    assert line.startswith(f"error: refused {packed['submission']}: ")
    assert "damaged" in line or "sha256 mismatch" in line, line
    assert verifier_temporaries() <= before


def _file_info(name: str, size: int) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.size = size
    return info


def _unsafe(kind: str) -> tarfile.TarInfo:
    if kind == "parent":
        return _file_info("../escaped.txt", 5)
    if kind == "absolute":
        return _file_info("/tmp/escaped.txt", 5)
    info = tarfile.TarInfo("learnsees__CostCartPole-v0/random/seed-0/run.json")
    info.type = {"symlink": tarfile.SYMTYPE, "hardlink": tarfile.LNKTYPE}.get(kind, tarfile.CHRTYPE)
    info.linkname = "../../../../escaped.txt"
    return info


UNSAFE = {
    "parent": "leaves the pack",
    "absolute": "has an absolute path",
    "symlink": "is a link",
    "hardlink": "is a link",
    "device": "is not a regular file",
}


@pytest.mark.parametrize("kind", list(UNSAFE))
def test_a_member_that_leaves_the_pack_is_refused_before_anything_is_extracted(
    packed, tmp_path, kind
):
    """The genuine manifest first, then the unsafe member, then the genuine files."""
    entries = members(packed["pack"])
    info = _unsafe(kind)
    (tmp_path / "unsafe").mkdir()
    bad = write_tar(tmp_path / "unsafe" / "pack.tar.xz",
                    [entries[0], (info, b"evil\n"), *entries[1:]])  # fmt: skip
    before = verifier_temporaries()
    line = refusal(invoke("verify", packed["submission"], "--logs", bad, "--strict"))
    assert UNSAFE[kind] in line, line
    assert verifier_temporaries() <= before
    assert not (tmp_path / "escaped.txt").exists()
    assert not Path("/tmp/escaped.txt").exists()
    assert sorted(p.name for p in (tmp_path / "unsafe").iterdir()) == ["pack.tar.xz"]


def test_a_member_that_leaves_the_pack_is_refused_from_a_url_as_it_arrives(packed, served):
    """Last in a pack read from a URL (read once, so its members are checked one by one)."""
    entries = members(packed["pack"])
    folder = packed["pack"].parent
    bad = write_tar(folder / "unsafe-last.tar.xz", [*entries, (_unsafe("parent"), b"evil\n")])
    try:
        before = verifier_temporaries()
        line = refusal(invoke("verify", packed["submission"], "--logs",
                              f"{served}/{bad.name}", "--strict"))  # fmt: skip
        assert "member '../escaped.txt' leaves the pack" in line, line
        assert verifier_temporaries() <= before
        assert not (folder.parent / "escaped.txt").exists()
    finally:
        bad.unlink()


def test_a_member_changed_with_its_manifest_is_refused_by_the_submissions_sha256(
    packed, tmp_path
):
    """run.json edited and its manifest line rehashed: only the submission's own sha256 can
    tell, and it does."""
    entries = members(packed["pack"])
    manifest = json.loads(entries[0][1])
    index = next(i for i, (info, _) in enumerate(entries) if info.name.endswith("run.json"))
    info, data = entries[index]
    changed = data[:-1] + (b" " if data[-1:] != b" " else b"\t")  # the same size
    line = next(m for m in manifest["members"] if m["path"] == info.name)
    line["bytes"], line["sha256"] = len(changed), hashlib.sha256(changed).hexdigest()
    manifest_bytes = json.dumps(manifest).encode()
    entries[0] = (_file_info(MANIFEST_NAME, len(manifest_bytes)), manifest_bytes)
    entries[index] = (_file_info(info.name, len(changed)), changed)
    bad = write_tar(tmp_path / "rehashed.tar.xz", entries)
    message = refusal(invoke("verify", packed["submission"], "--logs", bad))
    assert f"pack member {info.name} differs from the submission (sha256 mismatch)" in message


def test_a_pack_for_another_submission_or_without_a_file_is_refused(packed, tmp_path):
    entries = members(packed["pack"])
    short = write_tar(tmp_path / "short.tar.xz", entries[:-1])
    assert "ends before its member" in refusal(
        invoke("verify", packed["submission"], "--logs", short))
    manifest = json.loads(entries[0][1])
    manifest["submission_id"] = "someone-else-0123456789"
    manifest_bytes = json.dumps(manifest).encode()
    other = write_tar(tmp_path / "other.tar.xz",
                      [(_file_info(MANIFEST_NAME, len(manifest_bytes)), manifest_bytes),
                       *entries[1:]])  # fmt: skip
    assert "the pack is for submission 'someone-else-0123456789'" in refusal(
        invoke("verify", packed["submission"], "--logs", other))


@pytest.mark.parametrize(("change", "reason"), [
    (lambda m: m["members"][0].update(path=7), "a field of the wrong type"),
    (lambda m: m["members"][0].update(bytes=1 << 40), "more than its file can take"),
    (lambda m: m["members"][0].update(of="../../escaped.txt"), "no file of the submission"),
    (lambda m: m.update(format="tar 9"), "is not 'learnsees-log-pack 1'"),
])
def test_a_manifest_that_does_not_fit_is_refused(packed, tmp_path, change, reason):
    entries = members(packed["pack"])
    manifest = json.loads(entries[0][1])
    change(manifest)
    manifest_bytes = json.dumps(manifest).encode()
    bad = write_tar(tmp_path / "manifest.tar.xz",
                    [(_file_info(MANIFEST_NAME, len(manifest_bytes)), manifest_bytes),
                     *entries[1:]])  # fmt: skip
    assert reason in refusal(invoke("verify", packed["submission"], "--logs", bad))


def test_verify_logs_dir_still_works(packed):
    result = invoke("verify", packed["submission"], "--logs", packed["runs"], "--strict")
    assert result.exit_code == 0 and ": verified (" in result.stdout, result.stderr
    assert "log pack" not in result.stdout


# -- the submission's URL and the board ---------------------------------------------------------


def test_a_pack_url_that_is_no_http_url_is_refused(packed, tmp_path):
    board = tmp_path / "board"
    line = refusal(invoke("submit", packed["runs"], "--name", "x", "--board", board,
                          "--pack-url", "file:///etc/passwd"))  # fmt: skip
    assert "--pack-url must be an http:// or https:// URL" in line
    assert not board.exists()


def test_every_published_submission_still_fits_the_schema():
    published = sorted((SCHEMA_PATH.parent / "submissions").glob("*.json"))
    for path in published:
        assert schema_error(json.loads(path.read_text())) is None, path


def test_the_board_page_links_the_pack_of_a_submission_that_gives_its_url(packed, tmp_path):
    board = tmp_path / "board"
    shutil.copytree(packed["board"], board)
    result = invoke("leaderboard", "--board", board)
    assert result.exit_code == 0, result.stderr
    page = (board / "index.html").read_text()
    assert page.count(f'<a class="pack" href="{PACK_URL}">log pack</a>') == 1
