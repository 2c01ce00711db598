"""Storage faults answered as faults, made for real (root): the data folder on a 4 MiB tmpfs
that fills up, on a loop-mounted ext4 image that the kernel turns read-only mid-study (ext4's
``errors=remount-ro``, set off by ``trigger_fs_error``: what a failing disk does), and on a
bind mount made read-only before the start and for the export. Every write the disk refuses
is a 503 with its reason and Retry-After, nothing refused is acknowledged, nothing
acknowledged is lost, and the study goes on by itself once the disk takes writes again."""

import contextlib
import errno
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from study_server import TOKEN, Server, free_port

LIPSYNC = Path(sys.executable).with_name("lipsync")

ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason="making real disk faults needs root (mount)")


def sh(*cmd):
    subprocess.run(cmd, check=True, capture_output=True, text=True)


@contextlib.contextmanager
def mounted(*cmds_and_target):
    *cmds, target = cmds_and_target
    Path(target).mkdir(parents=True, exist_ok=True)
    try:
        for c in cmds:
            sh(*c)
        yield Path(target)
    finally:
        subprocess.run(["umount", "-l", str(target)], capture_output=True)


def call(server, method, path, token=None, body=None):
    """(status, headers, JSON body) of one call."""
    req = urllib.request.Request(f"http://127.0.0.1:{server.port}{path}", method=method,
                                 data=None if body is None else json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json",
                                          **({"Authorization": f"Bearer {token}"} if token else {})})
    try:
        with urllib.request.urlopen(req, timeout=20) as r:
            return r.status, r.headers, json.loads(r.read() or b"{}")
    except urllib.error.HTTPError as e:
        return e.code, e.headers, json.loads(e.read() or b"{}")


def stored_units(data: Path) -> set[tuple[str, str]]:
    db = sqlite3.connect(f"file:{data / 'study.sqlite'}?mode=ro", uri=True)
    try:
        return set(db.execute("SELECT participant_id, unit FROM submissions"))
    finally:
        db.close()


def answer(server, tokens, acked, limit):
    """Answer up to ``limit`` units round-robin (each trial played first); stop at the first
    503 and return it as (status, headers, body), else None. ``acked`` collects (participant,
    unit) of every acknowledged answer."""
    from study_driver import answer_for

    class U:
        def __init__(self, d):
            self.kind, self.payload, self.name = d["kind"], d["payload"], d["unit"]

    tokens = list(tokens)
    for i in range(limit):
        pid, token = tokens[i % len(tokens)]
        code, headers, nxt = call(server, "GET", "/api/session/next", token)
        if code == 503:
            return code, headers, nxt
        if nxt["kind"] == "done":
            continue
        if nxt["kind"] == "trial":
            code, headers, body = call(server, "POST", "/api/session/events", token, {
                "batch_id": f"play-{nxt['unit']}"[:64], "unit": nxt["unit"], "items": [{"kind": "play", "t": 1.0}]})
            if code == 503:
                return code, headers, body
        code, headers, body = call(server, "POST", "/api/session/submit", token, {
            "submission_id": f"{pid}-{nxt['unit']}", "unit": nxt["unit"], "answer": answer_for(U(nxt))})
        if code == 503:
            return code, headers, body
        assert code == 200, body
        acked.add((pid, nxt["unit"]))
    return None


def enrol(server, n):
    out = []
    for _ in range(n):
        code, _, p = call(server, "POST", "/api/participants", TOKEN, {})
        assert code == 200, p
        out.append((p["participant_id"], p["token"]))
    return out


@ROOT_ONLY
def test_a_full_disk_pauses_the_study_and_it_resumes(stimuli_set, tmp_path):
    with mounted(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(tmp_path / "disk")], tmp_path / "disk") as disk:
        data = disk / "data"
        s = Server(stimuli_set, data).start()
        try:
            tokens, acked = enrol(s, 20), set()
            assert answer(s, tokens, acked, 20) is None  # some answers in first
            # Fill what is left of the disk.
            with open(disk / "filler", "wb") as f, contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
                    os.fsync(f.fileno())
            # The WAL reuses pages it already has: answers may still go in, until one does not.
            refused = answer(s, tokens, acked, 3000)
            assert refused is not None, "the disk never filled"
            code, headers, body = refused
            assert code == 503 and body["paused"] and body["reason"] == "disk full", body
            assert int(headers["Retry-After"]) > 0 and "nothing of this request was stored" in body["detail"]
            code, _, health = call(s, "GET", "/api/health", TOKEN)
            assert code == 200 and health["storage"] == "paused" and health["reason"] == "disk full"
            assert acked <= stored_units(data)  # nothing acknowledged is lost
            # Space again: the same participants go on, and the alarm clears with the next write.
            (disk / "filler").unlink()
            more = set()
            assert answer(s, tokens, more, 12) is None and more
            assert call(s, "GET", "/api/health", TOKEN)[2] == {"storage": "ok"}
            assert acked | more <= stored_units(data)
        finally:
            s.kill()


@ROOT_ONLY
def test_a_disk_turned_read_only_mid_study_pauses_it(stimuli_set, tmp_path):
    image = tmp_path / "disk.img"
    with open(image, "wb") as f:
        f.truncate(64 * 2**20)
    if not (shutil.which("mkfs.ext4") and shutil.which("losetup")):
        pytest.skip("needs e2fsprogs and util-linux (mkfs.ext4, losetup)")
    sh("mkfs.ext4", "-q", str(image))
    loop = subprocess.run(["losetup", "-f", "--show", str(image)], capture_output=True, text=True)
    if loop.returncode != 0:
        pytest.skip(f"no loop device here ({loop.stderr.strip()})")
    dev = loop.stdout.strip()
    mnt = tmp_path / "mnt"
    try:
        with mounted(["mount", "-o", "errors=remount-ro", dev, str(mnt)], mnt):
            if not Path(f"/sys/fs/ext4/{Path(dev).name}/trigger_fs_error").exists():
                pytest.skip("this kernel has no ext4 trigger_fs_error (Linux 5.14 and later)")
            data = mnt / "data"
            s = Server(stimuli_set, data).start()
            try:
                tokens, acked = enrol(s, 4), set()
                assert answer(s, tokens, acked, 16) is None
                # The kernel's answer to a failing disk: the file system goes read-only.
                Path(f"/sys/fs/ext4/{Path(dev).name}/trigger_fs_error").write_text("lipsync test\n")
                refused = answer(s, tokens, acked, 4)
                assert refused is not None
                code, headers, body = refused
                assert code == 503 and body["reason"] in ("read-only", "I/O error"), body
                assert "Retry-After" in headers
                health = call(s, "GET", "/api/health", TOKEN)[2]
                assert health["storage"] == "paused", health
            finally:
                s.kill()
        # Mounted again (repaired): every acknowledged answer is there, and the study goes on.
        subprocess.run(["e2fsck", "-fy", dev], capture_output=True)
        with mounted(["mount", dev, str(mnt)], mnt):
            assert acked <= stored_units(mnt / "data")
            s = Server(stimuli_set, mnt / "data").start()
            try:
                assert answer(s, tokens, acked, 4) is None
            finally:
                s.kill()
    finally:
        subprocess.run(["losetup", "-d", dev], capture_output=True)


@ROOT_ONLY
def test_a_read_only_or_missing_folder_at_start_is_one_line_and_exit_2(stimuli_set, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    with mounted(["mount", "--bind", str(src), str(tmp_path / "ro")],
                 ["mount", "-o", "remount,bind,ro", str(tmp_path / "ro")], tmp_path / "ro") as ro:
        for data in (ro, ro / "new", tmp_path / "no" / "such" / "data"):
            r = subprocess.run([LIPSYNC, "study", "serve", "--stimuli", stimuli_set, "--data", data,
                                "--port", str(free_port())], capture_output=True, text=True, timeout=120)
            assert r.returncode == 2, (data, r.stderr)
            assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
            assert str(data) in r.stderr and "study server on" not in r.stdout


@ROOT_ONLY
def test_export_reads_a_read_only_study(stimuli_set, tmp_path):
    """An archived study (read-only mount), left as a crash leaves it (its WAL not merged), and
    one closed cleanly: both export, with every answer."""
    data = tmp_path / "data"
    s = Server(stimuli_set, data).start()
    tokens, acked = enrol(s, 2), set()
    assert answer(s, tokens, acked, 10) is None
    s.kill()  # -9: study.sqlite-wal holds the answers
    assert (data / "study.sqlite-wal").exists()
    clean = tmp_path / "clean"
    shutil.copytree(data, clean)
    db = sqlite3.connect(clean / "study.sqlite")
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    db.execute("PRAGMA journal_mode=DELETE")  # as a backup tool may leave it: no -wal, no -shm
    db.close()
    for folder in (data, clean):
        with mounted(["mount", "--bind", str(folder), str(tmp_path / "ro")],
                     ["mount", "-o", "remount,bind,ro", str(tmp_path / "ro")], tmp_path / "ro") as ro:
            with pytest.raises(OSError) as e:
                (ro / "probe").write_text("x")
            assert e.value.errno == errno.EROFS
            out = tmp_path / f"export-{folder.name}"
            r = subprocess.run([LIPSYNC, "study", "export", "--data", ro, "-o", out], capture_output=True,
                               text=True, timeout=120)
            assert r.returncode == 0, r.stderr
            import pandas as pd
            ratings = pd.read_csv(out / "ratings.csv")
            trials = {(p, u) for p, u in acked if u.startswith(("trial", "practice"))}
            assert len(ratings) == 7 * len(trials)


def test_disk_faults_are_told_apart():
    """What SQLite and the system say of a disk, read as the reason the server answers."""
    import errno as e
    import sqlite3 as sq

    from study_app.store import storage_fault

    cases = [(sq.OperationalError("database or disk is full"), "disk full"),
             (sq.OperationalError("attempt to write a readonly database"), "read-only"),
             (sq.OperationalError("disk I/O error"), "I/O error"),
             (OSError(e.ENOSPC, "No space left on device"), "disk full"),
             (OSError(e.EROFS, "Read-only file system"), "read-only"),
             (OSError(e.EIO, "Input/output error"), "I/O error")]
    for err, reason in cases:
        assert storage_fault(err).reason == reason, err
    assert storage_fault(sq.OperationalError("no such table: x")) is None  # a bug, not the disk
    assert storage_fault(ValueError("x")) is None
