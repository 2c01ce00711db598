"""A study's data folder: one server at a time (a lock held for the server's life), the
protocol and stimulus set fixed at the first start, and the study opened again from what the
folder itself recorded (for the export and the analysis), read-only.

The store's ``meta`` table is the record: ``study`` (the hashes, the conditions, where the
protocol and set were read from) and ``protocol:<sha256>`` (the whole protocol as it was
served: its statements, scale, questionnaires and pages), so an export scores every answer
with the protocol it was given under, whatever has become of the protocol's files since.
``study.json`` mirrors ``study`` for people and tools that do not read SQLite.
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path

from lipsync_core.errors import InputError
from lipsync_core.fileio import write_json
from study_app.protocol import Protocol, from_snapshot, load_protocol, snapshot
from study_app.sessions import Study
from study_app.store import StorageError, Store, now

LOCK_NAME = "server.lock"


class FolderLock:
    """An exclusive `fcntl.flock` on ``FOLDER/server.lock``, held until `release` or the
    process ends (the kernel drops it then, so a crash leaves no stale lock); the file says
    which server holds it."""

    def __init__(self, folder: str | Path, address: str):
        self.path = Path(folder) / LOCK_NAME
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(self.fd)
            os.close(self.fd)
            raise InputError(f"another study server is running on this data folder (pid "
                             f"{holder.get('pid', '?')}, {holder.get('address', 'address unknown')}, "
                             f"since {holder.get('since', '?')}): stop it first, or serve another "
                             f"--data folder", str(folder)) from None
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, json.dumps({"pid": os.getpid(), "address": address, "since": now()}).encode(), 0)
        os.fsync(self.fd)

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the flock
            self.fd = None


def _holder(fd: int) -> dict:
    try:
        return json.loads(os.pread(fd, 4096, 0) or b"{}")
    except (OSError, ValueError):
        return {}


def check_folder(folder: str | Path) -> Path:
    """The data folder, made if only its last part is missing; refused (one line, exit 2) when
    it cannot be made or written: a study must not start where its answers cannot be kept."""
    folder = Path(folder)
    if not folder.exists():
        if not folder.parent.is_dir():
            raise InputError(f"the folder {folder.parent} does not exist (make it, or choose "
                             "another --data)", str(folder))
        try:
            folder.mkdir()
        except OSError as e:
            raise InputError(f"cannot make the data folder ({e.strerror})", str(folder)) from None
    if not folder.is_dir():
        raise InputError("not a folder (--data names the study's data folder)", str(folder))
    probe = folder / f".write-check-{os.getpid()}"
    try:
        with open(probe, "wb") as f:
            f.write(b"0")
            os.fsync(f.fileno())
        probe.unlink()
    except OSError as e:
        raise InputError(f"the data folder cannot be written ({e.strerror}); the study needs a "
                         "writable folder for its answers", str(folder)) from None
    return folder


def fix_study(store: Store, folder: Path, protocol: Protocol, stimuli: Path, stimuli_sha: str,
              conditions: list[tuple[str, str]]) -> None:
    """Record the study's protocol and stimulus set at its first start; refuse (exit 2, naming
    both hashes) a later start with another protocol or set, or a folder whose participants
    answered under a protocol this one is not."""
    record = {"protocol": str(Path(protocol.source).resolve()), "stimuli": str(stimuli.resolve()),
              "conditions": [list(c) for c in conditions], "protocol_sha256": protocol.sha256,
              "stimuli_sha256": stimuli_sha, "fixed_at": now()}
    raw = store.meta("study")
    if raw is not None:
        was = json.loads(raw)
        changed = [f"{what} {was[key][:12]} (then {was[where]}), now {new[:12]} ({path})"
                   for what, key, where, new, path in (
                       ("protocol", "protocol_sha256", "protocol", protocol.sha256, protocol.source),
                       ("stimulus set", "stimuli_sha256", "stimuli", stimuli_sha, stimuli))
                   if was[key] != new]
        if changed:
            raise InputError("this study was started with another " + "; and ".join(changed)
                             + ": its answers are scored with what it was given under, so serve "
                             "the original protocol and set, or start a new --data folder",
                             str(folder))
        record["fixed_at"] = was.get("fixed_at", record["fixed_at"])
    else:
        # A folder from before the record: its participants must have seen this protocol.
        others = {r["protocol_sha256"] for r in store.query(
            "SELECT DISTINCT protocol_sha256 FROM participants")} - {protocol.sha256, protocol.file_sha256}
        if others:
            raise InputError(f"participants of this study answered under protocol {sorted(others)[0][:12]}"
                             f", not {protocol.sha256[:12]} ({protocol.source}): serve that protocol, or "
                             "start a new --data folder", str(folder))
    with store.transaction() as db:
        db.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (f"protocol:{protocol.sha256}",
                                                               snapshot(protocol)))
        db.execute("INSERT OR REPLACE INTO meta VALUES ('study', ?)", (json.dumps(record),))
    if not (folder / "study.json").exists() or raw is None:
        write_json(folder / "study.json", {k: v for k, v in record.items() if k != "fixed_at"})


def open_study(folder: str | Path):
    """The study in data folder ``folder`` as it was served, opened read-only: its recorded
    protocol (or, for a folder from before the record, the one study.json names), conditions
    and set hash. The caller closes ``study.store``."""
    folder = Path(folder)
    cfg_path = folder / "study.json"
    if not (folder / "study.sqlite").exists():
        raise InputError("not a study data folder (no study.sqlite; was it served?)", str(folder))
    try:
        store = Store(folder, readonly=True)
    except (OSError, StorageError) as e:
        raise InputError(f"cannot read the study's store ({e})", str(folder / "study.sqlite")) from None
    raw = store.meta("study")
    if raw is not None:
        cfg = json.loads(raw)
        protocol = from_snapshot(store.meta(f"protocol:{cfg['protocol_sha256']}"))
    else:
        if not cfg_path.exists():
            store.close()
            raise InputError("a study.sqlite without study.json (the server writes it at start)", str(folder))
        cfg = json.loads(cfg_path.read_text())
        protocol = load_protocol(cfg["protocol"])
    return Study(protocol, store, [tuple(c) for c in cfg["conditions"]], cfg.get("stimuli_sha256"))
