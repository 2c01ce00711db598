"""The study's SQLite store: every answer committed (WAL, synchronous=FULL) before it is
acknowledged; submissions keyed by a client-made id so a retry is idempotent."""

from __future__ import annotations

import json
import secrets
import sqlite3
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
  received_at TEXT NOT NULL, PRIMARY KEY (participant_id, batch_id));
CREATE TABLE IF NOT EXISTS poses (
  participant_id TEXT NOT NULL, unit TEXT NOT NULL, t REAL NOT NULL, head TEXT, left_hand TEXT,
  right_hand TEXT);
"""


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class Store:
    """One SQLite file in ``folder`` (``study.sqlite``). Thread-safe: one connection, one lock."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder) / "study.sqlite"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.execute("PRAGMA foreign_keys=ON")
        self.db.executescript(SCHEMA)
        self.lock = threading.Lock()

    def close(self) -> None:
        self.db.close()

    def transaction(self):
        return _Tx(self)

    def query(self, sql: str, args=()) -> list[sqlite3.Row]:
        with self.lock:
            self.db.row_factory = sqlite3.Row
            try:
                return list(self.db.execute(sql, args))
            finally:
                self.db.row_factory = None

    def secret(self, name: str) -> bytes:
        """A random 32-byte secret of this study, made on first use and kept in the store's
        ``meta`` table (so it lives and dies with the data folder)."""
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
    """BEGIN IMMEDIATE ... COMMIT under the store's lock; the commit is durable on return."""

    def __init__(self, store: Store):
        self.store = store

    def __enter__(self) -> sqlite3.Connection:
        self.store.lock.acquire()
        self.store.db.execute("BEGIN IMMEDIATE")
        return self.store.db

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self.store.db.execute("ROLLBACK" if exc_type else "COMMIT")
        finally:
            self.store.lock.release()
