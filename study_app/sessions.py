"""Participants' sessions: the state machine the server owns.

A session is a list of units: consent, demographics, the practice trial, each trial, the VR UX
questionnaire, the TLX ratings, the TLX pairs, comments, debrief. The next unit is the first
without a submission, so a reload or a server crash resumes exactly there. A submission names its
unit and carries a client-made id: the same id again returns the same acknowledgement; an answer
for a unit already done, or not yet reached, is refused.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from study_app.answers import AnswerError, check_answer
from study_app.contract import tlx_dimensions
from study_app.design import trial_order
from study_app.protocol import Protocol, from_snapshot
from study_app.store import Store, content_digest, now, token_hash


def participant_mode(modes: set[str]) -> str | None:
    """Where a participant rated, from the modes of their trials: the one, ``mixed``, or None
    before the first trial (the export's and the dashboard's rule)."""
    modes = set(modes) - {None}
    return next(iter(modes)) if len(modes) == 1 else ("mixed" if modes else None)


class StudyError(Exception):
    """A refused request: ``status`` is the HTTP status the server answers with."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Unit:
    name: str  # e.g. "consent", "trial:3", "tlx_pairs"
    kind: str  # consent | questionnaire | trial | tlx_ratings | tlx_pairs | text | debrief
    payload: dict  # what the client needs to show it (no method names: blinding)


class Study:
    """Sessions of one protocol and one stimulus set, stored in ``store``."""

    def __init__(
        self,
        protocol: Protocol,
        store: Store,
        conditions: list[tuple[str, str]],
        stimuli_sha256: str | None = None,
    ):
        self.protocol, self.store, self.conditions = protocol, store, conditions
        self.stimuli_sha256 = stimuli_sha256
        self._id_key: bytes | None = None
        self._protocols: dict[str, Protocol] = {}

    def protocol_of(self, p: dict) -> Protocol:
        """The protocol participant ``p`` was given (recorded in the store when first served):
        the one that lays out and scores their session, whatever the current protocol is."""
        sha = p["protocol_sha256"]
        if sha in (self.protocol.sha256, self.protocol.file_sha256):
            return self.protocol
        if sha not in self._protocols:
            raw = self.store.meta(f"protocol:{sha}")  # recorded at the study's first start
            if raw is None:
                raise StudyError(f"participant {p['participant_id']} answered under protocol {sha[:12]}, "
                                 "which this data folder does not record", 409)
            self._protocols[sha] = from_snapshot(raw)
        return self._protocols[sha]

    def stimulus_id(self, participant_id: str, phrase: str, method: str) -> str:
        """The opaque id participant ``participant_id`` sees for ``phrase`` by ``method``.

        Blinding: ids are keyed by a secret of this study (in its store), per participant, so
        neither the public inputs (protocol, phrase, method) nor another participant's ids give a
        method away."""
        if self._id_key is None:
            self._id_key = self.store.secret("stimulus_ids")
        msg = f"{participant_id}\0{phrase}\0{method}".encode()
        return "s" + hmac.new(self._id_key, msg, hashlib.sha256).hexdigest()[:20]

    def practice_id(self, participant_id: str, phrase: str) -> str:
        """The practice phrase's id for this participant (as opaque as a trial's)."""
        return self.stimulus_id(participant_id, phrase, "\0practice")

    def stimulus_of(self, participant_id: str, key: str) -> tuple[str, str] | None:
        """The (phrase, method) behind an id this participant was given, else None; the
        practice's id gives (phrase, None)."""
        given = key.encode("utf-8", "replace")  # compare_digest takes ASCII str only; any bytes
        if self.protocol.practice and hmac.compare_digest(
                self.practice_id(participant_id, self.protocol.practice).encode(), given):
            return self.protocol.practice, None
        for phrase, method in self.conditions:
            if hmac.compare_digest(self.stimulus_id(participant_id, phrase, method).encode(), given):
                return phrase, method
        return None

    # --- enrolment -------------------------------------------------------------------------
    def _enrolment_token(self, request_id: str) -> str:
        # Derived, not drawn: a retried request gets the same link back, although the store
        # keeps only the token's hash. Without the study's secret the request id gives nothing.
        key = self.store.secret("enrolment_tokens")
        return hmac.new(key, request_id.encode(), hashlib.sha256).hexdigest()[:32]

    def enrol(self, participant_id: str | None = None, request_id: str | None = None) -> dict:
        """Create a participant (P001, P002, ... unless given) with its order and token.

        ``request_id`` (client-made, kept across retries) makes the call idempotent: the same
        id again returns the same participant and token, so a reply lost to a crash or a
        dropped connection leaves no participant whose link nobody received."""
        token = self._enrolment_token(request_id) if request_id else secrets.token_urlsafe(24)
        with self.store.transaction() as db:
            if request_id:
                prior = db.execute("SELECT e.participant_id, p.token, p.enrolment_index FROM enrolments e "
                                   "JOIN participants p USING (participant_id) WHERE request_id = ?",
                                   (request_id,)).fetchone()
                if prior is not None:
                    pid, stored, index = prior
                    if participant_id is not None and participant_id != pid:
                        raise StudyError("this request id enrolled another participant", 409)
                    if stored != token_hash(token):
                        raise StudyError(f"{pid} was enrolled by this request and has a new link since "
                                         "(re-issue its link instead)", 409)
                    return {"participant_id": pid, "token": token, "enrolment_index": index,
                            "duplicate": True}
            index = db.execute("SELECT COALESCE(MAX(enrolment_index) + 1, 0) FROM participants").fetchone()[0]
            taken = {r[0] for r in db.execute("SELECT participant_id FROM participants")}
            pid = participant_id
            if pid is None:  # the next free number: a manual P010 must not block P010's turn
                n = index + 1
                while f"P{n:03d}" in taken:
                    n += 1
                pid = f"P{n:03d}"
            if pid in taken:
                raise StudyError(f"participant {pid} exists (re-issue its link instead)", 409)
            seed = secrets.randbits(31)
            order = trial_order(self.conditions, self.protocol.scheme, seed, index)
            rng = np.random.default_rng(seed)
            pairs = [list(p) for p in combinations(tlx_dimensions(), 2)]
            pairs = [pairs[i][::-1] if rng.random() < 0.5 else pairs[i] for i in rng.permutation(len(pairs))]
            db.execute(
                "INSERT INTO participants VALUES (?,?,?,?,?,?,?,?,?,?,NULL,NULL)",
                (
                    pid,
                    index,
                    token_hash(token),
                    self.protocol.scheme,
                    None if self.protocol.scheme == "latin_square" else seed,
                    json.dumps(order),
                    json.dumps(pairs),
                    self.protocol.sha256,
                    self.stimuli_sha256,
                    now(),
                ),
            )
            if request_id:
                db.execute("INSERT INTO enrolments VALUES (?, ?, ?)", (request_id, pid, now()))
        return {"participant_id": pid, "token": token, "enrolment_index": index, "duplicate": False}

    def reissue_token(self, participant_id: str) -> dict:
        """A new session token for ``participant_id``; the old one stops working. For a link
        lost (a crash between enrolling and answering, a closed tab) or leaked: the session
        resumes where its answers stop."""
        token = secrets.token_urlsafe(24)
        with self.store.transaction() as db:
            cur = db.execute("UPDATE participants SET token = ? WHERE participant_id = ?",
                             (token_hash(token), participant_id))
            if cur.rowcount == 0:
                raise StudyError(f"no participant {participant_id}", 404)
        return {"participant_id": participant_id, "token": token}

    def participant(self, token: str) -> dict:
        rows = self.store.query("SELECT * FROM participants WHERE token = ?", (token_hash(token),))
        if not rows:
            raise StudyError("unknown session token", 401)
        return dict(rows[0])

    # --- units -----------------------------------------------------------------------------
    def units(self, p: dict) -> list[Unit]:
        proto = self.protocol_of(p)
        order = [tuple(x) for x in json.loads(p["trial_order"])]
        out: list[Unit] = []
        for step in proto.steps:
            if step == "consent":
                out.append(Unit("consent", "consent", {"message": self.message("consent", proto)}))
            elif step in ("demographics", "vrux"):
                q = proto.questionnaires[step]
                out.append(
                    Unit(
                        step,
                        "questionnaire",
                        {"items": q.get("items", []), "scale": q.get("scale"), "anchors": q.get("anchors")},
                    )
                )
            elif step == "practice" and proto.practice:
                out.append(Unit("practice", "trial", self._trial_payload(p, proto, proto.practice, None, -1)))
            elif step == "trials":
                out += [
                    Unit(f"trial:{i}", "trial", self._trial_payload(p, proto, ph, m, i))
                    for i, (ph, m) in enumerate(order)
                ]
            elif step == "tlx":
                q = proto.questionnaires["tlx"]
                out.append(
                    Unit("tlx_ratings", "tlx_ratings", {"dimensions": q["dimensions"], "scale": q["scale"]})
                )
                out.append(
                    Unit(
                        "tlx_pairs",
                        "tlx_pairs",
                        {"pairs": json.loads(p["tlx_pairs"]), "dimensions": q["dimensions"]},
                    )
                )
            elif step == "comments":
                out.append(Unit("comments", "text", {"fields": ["lipsync", "experiment"],
                                                     "message": self.message("text", proto)}))
            elif step == "debrief":
                methods = sorted({m for _, m in self.conditions})
                out.append(Unit("debrief", "debrief", {"methods": len(methods),
                                                       "message": self.message("debrief", proto)}))
        return out

    def message(self, name: str, protocol: Protocol | None = None) -> dict:
        """A page of text from the protocol (default: the current one), {methods} filled in."""
        n = len({m for _, m in self.conditions})
        pages = (protocol or self.protocol).messages
        return {k: v.replace("{methods}", str(n)) for k, v in pages.get(name, {}).items()}

    def _trial_payload(self, p: dict, proto: Protocol, phrase: str, method: str | None, index: int) -> dict:
        # Blinding: the client sees an opaque stimulus id, never the method (nor, by a shared
        # id, that a trial is the practice).
        pid = p["participant_id"]
        opaque = self.stimulus_id(pid, phrase, method) if method else self.practice_id(pid, phrase)
        return {
            "trial_index": index,
            "stimulus": opaque,
            "phrase": phrase,
            "aspects": [{"id": a, "statement": proto.statements[a]} for a in proto.aspects],
            "scale_points": proto.scale_points,
            "labels": proto.labels,
        }

    def unit_count(self) -> int:
        """How many units every session has (without building their payloads)."""
        per = {"trials": len(self.conditions), "tlx": 2, "practice": int(bool(self.protocol.practice)),
               "done": 0}
        return sum(per.get(step, 1) for step in self.protocol.steps)

    def progress(self) -> list[dict]:
        """Each participant's answered and total units, times (UTC, ISO 8601) and where their
        trials were rated (``vr``, ``desktop``, ``mixed``, or None before the first), in order of
        enrolment (three queries)."""
        done = dict(self.store.query(
            "SELECT participant_id, COUNT(*) FROM submissions GROUP BY participant_id"))
        modes: dict[str, set] = {}
        for r in self.store.query("SELECT DISTINCT participant_id, json_extract(payload, '$.mode') AS mode "
                                  "FROM submissions WHERE unit LIKE 'trial:%'"):
            modes.setdefault(r["participant_id"], set()).add(r["mode"])
        total = self.unit_count()
        return [{"participant_id": p["participant_id"], "done": done.get(p["participant_id"], 0),
                 "total": total, "started_at": p["started_at"], "finished_at": p["finished_at"],
                 "mode": participant_mode(modes.get(p["participant_id"], set()))}
                for p in self.store.query("SELECT participant_id, started_at, finished_at FROM participants "
                                          "ORDER BY enrolment_index")]

    def next_unit(self, token: str) -> Unit | None:
        return self.position(token)["unit"]

    def position(self, token: str) -> dict:
        """The next unit (None when done), its index among the session's units, their count, and
        the number of rated trials (the client's progress indicator)."""
        p = self.participant(token)
        done = self.store.done_units(p["participant_id"])
        units = self.units(p)
        step = next((i for i, u in enumerate(units) if u.name not in done), len(units))
        return {
            "unit": units[step] if step < len(units) else None,
            "step": step,
            "steps": len(units),
            "trials": sum(u.kind == "trial" and u.name != "practice" for u in units),
        }

    # --- answers ---------------------------------------------------------------------------
    def submit(self, token: str, submission_id: str, unit: str, answer: dict) -> dict:
        """Store one unit's answer (validated) and acknowledge it with what comes next."""
        p = self.participant(token)
        pid = p["participant_id"]
        prior = self.store.submission(submission_id)
        if prior is not None:
            if (
                prior["participant_id"] != pid
                or prior["unit"] != unit
                or json.loads(prior["payload"]) != answer
            ):
                raise StudyError("this submission id was used for another answer", 409)
            return self._ack(token, duplicate=True)
        units = self.units(p)
        done = self.store.done_units(pid)
        current = next((u for u in units if u.name not in done), None)
        target = next((u for u in units if u.name == unit), None)
        if target is None:
            raise StudyError(f"unknown step {unit!r}", 404)
        if unit in done:
            raise StudyError(f"{unit} is already answered", 409)
        if current is None or current.name != unit:
            raise StudyError(f"{unit} is not the next step ({current.name if current else 'done'} is)", 409)
        self._validate(target, answer, p)
        with self.store.transaction() as db:
            db.execute(
                "INSERT INTO submissions VALUES (?,?,?,?,?)",
                (submission_id, pid, unit, json.dumps(answer, sort_keys=True), now()),
            )
            if units[0].name == unit:
                db.execute("UPDATE participants SET started_at = ? WHERE participant_id = ?", (now(), pid))
            if units[-1].name == unit:
                db.execute("UPDATE participants SET finished_at = ? WHERE participant_id = ?", (now(), pid))
        return self._ack(token)

    def _ack(self, token: str, duplicate: bool = False) -> dict:
        nxt = self.next_unit(token)
        return {"ok": True, "duplicate": duplicate, "next": nxt.name if nxt else "done"}

    def _validate(self, u: Unit, a: dict, p: dict) -> None:
        proto = self.protocol_of(p)
        try:
            check_answer(u.kind, u.payload, a, aspects=proto.aspects, scale_points=proto.scale_points,
                         tlx_pairs=json.loads(p["tlx_pairs"]))
        except AnswerError as e:
            raise StudyError(f"{u.name}: {e}", 422) from None
        # Any playback the client reports counts: after a reload the draft remembers a play
        # whose event was lost, and the next press is logged as a replay.
        if u.kind == "trial" and proto.require_play and not self.store.query(
            "SELECT 1 FROM events WHERE participant_id = ? AND unit = ? AND kind IN ('play', 'replay') "
            "LIMIT 1",
            (p["participant_id"], u.name),
        ):
            raise StudyError(f"{u.name}: the phrase has not been played (the protocol requires a play "
                             "before rating; the client reports it as a 'play' or 'replay' event)", 409)

    # --- telemetry -------------------------------------------------------------------------
    def store_batch(self, token: str, batch_id: str, kind: str, rows: list[tuple]) -> dict:
        """Store one client batch of ``kind`` (events or poses) once: a retry with the same
        ``batch_id`` and the same rows is acknowledged as a duplicate and stores nothing; the
        id with other rows is a 409. Events are stamped with the time they were received."""
        pid = self.participant(token)["participant_id"]
        digest = content_digest(kind, rows)
        stamp = (now(),) if kind == "events" else ()
        rows = [(pid, *r, *stamp) for r in rows]
        with self.store.transaction() as db:
            prior = db.execute("SELECT kind, digest FROM batches WHERE participant_id = ? AND batch_id = ?",
                               (pid, batch_id)).fetchone()
            if prior is not None:
                if prior[0] != kind:
                    raise StudyError("this batch id was used for another kind of batch", 409)
                if prior[1] is not None and prior[1] != digest:
                    raise StudyError("this batch id was used for a batch with other content", 409)
                return {"ok": True, "stored": 0, "duplicate": True}
            if rows:
                db.executemany(f"INSERT INTO {kind} VALUES ({','.join('?' * len(rows[0]))})", rows)
            db.execute("INSERT INTO batches VALUES (?,?,?,?,?,?)",
                       (pid, batch_id, kind, len(rows), now(), digest))
        return {"ok": True, "stored": len(rows), "duplicate": False}
