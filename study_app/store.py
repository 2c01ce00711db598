"""The study's SQLite store: every answer committed (WAL, synchronous=FULL) before it is
acknowledged; submissions keyed by a client-made id so a retry is idempotent.

A write the disk refuses (full, read-only, an I/O error) raises `StorageError`: the server
answers it as a pause (503), never as an acknowledgement, and the next call opens the file
again, so the study resumes by itself once the disk does."""

from __future__ import annotations

import contextlib
import hashlib
import json
import secrets
import shutil
import sqlite3
import tempfile
import threading
from datetime import UTC, datetime
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS participants (
  participant_id TEXT PRIMARY KEY, enrolment_index INTEGER UNIQUE NOT NULL, token TEXT UNIQUE NOT NULL,
  order_scheme TEXT NOT NULL, order_seed INTEGER, trial_order TEXT NOT NULL, tlx_pairs TEXT NOT NULL,
  protocol_sha256 TEXT NOT NULL, stimuli_sha256 TEXT, created_at TEXT NOT NULL,
  started_at TEXT, finished_at TEXT);
CREATE TABLE IF NOT EXISTS submissions (
  submission_id TEXT PRIMARY KEY, participant_id TEXT NOT NULL, unit TEXT NOT NULL,
  payload TEXT NOT NULL, received_at TEXT NOT NULL,
  UNIQUE (participant_id, unit));
CREATE TABLE IF NOT EXISTS events (
  participant_id TEXT NOT NULL, unit TEXT NOT NULL, kind TEXT NOT NULL, client_time REAL,
  payload TEXT, received_at TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS batches (
  participant_id TEXT NOT NULL, batch_id TEXT NOT NULL, kind TEXT NOT NULL, stored INTEGER NOT NULL,
  received_at TEXT NOT NULL, digest TEXT, PRIMARY KEY (participant_id, batch_id));
CREATE TABLE IF NOT EXISTS poses (
  participant_id TEXT NOT NULL, unit TEXT NOT NULL, t REAL NOT NULL, head TEXT, left_hand TEXT,
  right_hand TEXT);
CREATE TABLE IF NOT EXISTS enrolments (
  request_id TEXT PRIMARY KEY, participant_id TEXT NOT NULL, received_at TEXT NOT NULL);
"""

#: How long (s) a client is asked to wait before retrying a write the disk refused.
RETRY_AFTER = 5


class StorageError(Exception):
    """The disk refused the store: ``reason`` is one of ``disk full``, ``read-only`` or
    ``I/O error``; ``detail`` is SQLite's or the system's own words."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason, self.detail = reason, detail


def storage_fault(e: BaseException) -> StorageError | None:
    """What a sqlite3 or OS error says of the disk, or None when it is not a disk fault."""
    import errno

    if isinstance(e, StorageError):
        return e
    text = str(e).lower()
    if isinstance(e, OSError):
        kind = {errno.ENOSPC: "disk full", errno.EDQUOT: "disk full", errno.EROFS: "read-only",
                errno.EACCES: "read-only", errno.EIO: "I/O error"}.get(e.errno)
        return StorageError(kind, e.strerror or text) if kind else None
    if not isinstance(e, sqlite3.DatabaseError):
        return None
    if "full" in text:
        return StorageError("disk full", str(e))
    if "readonly" in text or "read-only" in text:
        return StorageError("read-only", str(e))
    if "i/o" in text or "unable to open" in text or "malformed" in text:
        return StorageError("I/O error", str(e))
    return None


def token_hash(token: str) -> str:
    """What the store keeps of a session token: its SHA-256 (hex), so a copy of the database
    opens no session."""
    return hashlib.sha256(token.encode("utf-8", "replace")).hexdigest()


def content_digest(*parts) -> str:
    """SHA-256 (hex) of JSON-able ``parts``, canonical (sorted keys): what a retry must repeat."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class Store:
    """One SQLite file in ``folder`` (``study.sqlite``). Thread-safe: one connection, one lock.

    ``readonly``: open it for reading only (an archived, backed-up or read-only mounted study);
    where SQLite cannot read it in place (a WAL store on a read-only folder), a private copy
    of the database and its WAL is read instead."""

    def __init__(self, folder: str | Path, readonly: bool = False):
        self.path = Path(folder) / "study.sqlite"
        self.readonly = readonly
        self.lock = threading.Lock()
        self._copy: tempfile.TemporaryDirectory | None = None
        self._broken = False
        self.fault: StorageError | None = None  # the disk's last refusal, until a commit succeeds
        self.fault_since: str | None = None
        if readonly:
            self.db = self._open_readonly()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = self._connect()
            self.db.executescript(SCHEMA)
            self._migrate()

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=FULL")
        db.execute("PRAGMA foreign_keys=ON")
        return db

    def _open_readonly(self) -> sqlite3.Connection:
        if not self.path.exists():
            raise FileNotFoundError(self.path)
        try:
            db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, check_same_thread=False,
                                 isolation_level=None)
            db.execute("SELECT COUNT(*) FROM participants").fetchone()
            return db
        except sqlite3.DatabaseError:
            # WAL needs its -shm beside the file; on a read-only folder without one SQLite
            # cannot read in place. A copy of the file and its WAL holds every commit.
            self._copy = tempfile.TemporaryDirectory(prefix="lipsync-study-")
            for suffix in ("", "-wal"):
                src = self.path.with_name(self.path.name + suffix)
                if src.exists():
                    shutil.copyfile(src, Path(self._copy.name) / src.name)
            return sqlite3.connect(Path(self._copy.name) / self.path.name, check_same_thread=False,
                                   isolation_level=None)

    def _migrate(self) -> None:
        """Bring a store made by an earlier version up to this schema."""
        cols = {r[1] for r in self.db.execute("PRAGMA table_info(batches)")}
        if "digest" not in cols:
            self.db.execute("ALTER TABLE batches ADD COLUMN digest TEXT")
        with self.transaction() as db:
            if db.execute("SELECT 1 FROM meta WHERE key = 'token_hash'").fetchone() is None:
                # Stores before tokens were hashed kept them in plain text: hash them in place.
                for pid, tok in db.execute("SELECT participant_id, token FROM participants").fetchall():
                    db.execute("UPDATE participants SET token = ? WHERE participant_id = ?",
                               (token_hash(tok), pid))
                db.execute("INSERT INTO meta VALUES ('token_hash', 'sha256')")

    def close(self) -> None:
        self.db.close()
        if self._copy is not None:
            self._copy.cleanup()

    def _fault_of(self, e: BaseException) -> BaseException:
        """``e`` as the `StorageError` it stands for (noted, the connection to be opened
        again), or ``e`` itself where it is no disk fault: what the caller raises."""
        fault = storage_fault(e)
        return e if fault is None else self._faulted(fault)

    def _faulted(self, fault: StorageError) -> StorageError:
        self._broken = True
        if self.fault is None:
            self.fault_since = now()
        self.fault = fault
        return fault

    def _healthy(self) -> sqlite3.Connection:
        """The connection, opened again after a disk fault (a fault can leave it unusable)."""
        if self._broken:
            with contextlib.suppress(sqlite3.Error):
                self.db.close()
            try:
                self.db = self._connect()
            except sqlite3.Error as e:
                raise self._fault_of(e) from None
            self._broken = False
        return self.db

    def transaction(self):
        return _Tx(self)

    def query(self, sql: str, args=()) -> list[sqlite3.Row]:
        with self.lock:
            try:
                db = self._healthy()
                db.row_factory = sqlite3.Row
                try:
                    return list(db.execute(sql, args))
                finally:
                    db.row_factory = None
            except sqlite3.Error as e:
                raise self._fault_of(e) from None

    def meta(self, key: str) -> str | None:
        rows = self.query("SELECT value FROM meta WHERE key = ?", (key,))
        return rows[0]["value"] if rows else None

    def secret(self, name: str) -> bytes:
        """A random 32-byte secret of this study, made on first use and kept in the store's
        ``meta`` table (so it lives and dies with the data folder)."""
        if self.readonly:
            value = self.meta(name)
            return bytes.fromhex(value) if value else secrets.token_bytes(32)
        with self.transaction() as db:
            db.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (name, secrets.token_hex(32)))
            return bytes.fromhex(db.execute("SELECT value FROM meta WHERE key = ?", (name,)).fetchone()[0])

    def submission(self, submission_id: str):
        rows = self.query("SELECT participant_id, unit, payload FROM submissions WHERE submission_id = ?",
                          (submission_id,))
        return rows[0] if rows else None

    def done_units(self, participant_id: str) -> dict[str, dict]:
        rows = self.query("SELECT unit, payload FROM submissions WHERE participant_id = ?", (participant_id,))
        return {r["unit"]: json.loads(r["payload"]) for r in rows}


class _Tx:
    """BEGIN IMMEDIATE ... COMMIT under the store's lock; the commit is durable on return. A
    disk fault at any point rolls back and raises `StorageError`: nothing of it is stored."""

    def __init__(self, store: Store):
        self.store = store

    def __enter__(self) -> sqlite3.Connection:
        self.store.lock.acquire()
        try:
            db = self.store._healthy()
            db.execute("BEGIN IMMEDIATE")
        except BaseException as e:
            self.store.lock.release()
            raise self.store._fault_of(e) from None
        return db

    def __exit__(self, exc_type, exc, tb) -> bool:
        db = self.store.db
        try:
            if exc_type is None:
                try:
                    db.execute("COMMIT")
                    self.store.fault = self.store.fault_since = None
                    return False
                except sqlite3.Error as e:
                    exc = e
            if db.in_transaction:
                try:
                    db.execute("ROLLBACK")
                except sqlite3.Error:
                    self.store._broken = True
            fault = storage_fault(exc) if exc is not None else None
            if fault is None:
                if exc_type is None:
                    raise exc
                return False
            raise self.store._faulted(fault) from None
        finally:
            self.store.lock.release()
