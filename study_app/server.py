"""The study server (FastAPI): participants' sessions, the experimenter's calls, stimuli by
opaque id. Routes only; the state machine lives in `study_app.sessions`.

Participant calls carry their session token (``Authorization: Bearer ...``); experimenter calls
the experimenter token printed at start. Stimuli are served by opaque ids from the stimulus
set's manifest, never by path, so no request can reach another file.
"""

from __future__ import annotations

import hashlib
import io
import json
import secrets
import zipfile
from pathlib import Path

from fastapi import Depends, FastAPI, Header, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, Field

from lipsync_core.errors import InputError
from study_app.bundle import serve_bundle
from study_app.protocol import load_protocol
from study_app.sessions import Study, StudyError
from study_app.store import Store, now


class Submission(BaseModel):
    submission_id: str = Field(min_length=1, max_length=128)
    unit: str = Field(min_length=1, max_length=64)
    answer: dict


class Event(BaseModel):
    kind: str = Field(min_length=1, max_length=32)
    t: float | None = None  # client clock, s
    data: dict = Field(default_factory=dict)


class Pose(BaseModel):
    t: float  # s on the client's clock
    head: list[float] | None = Field(default=None, max_length=7)  # position xyz + quaternion
    left: list[float] | None = Field(default=None, max_length=7)
    right: list[float] | None = Field(default=None, max_length=7)


class Events(BaseModel):
    unit: str = Field(min_length=1, max_length=64)
    items: list[Event] = Field(max_length=2000)


class Poses(BaseModel):
    unit: str = Field(min_length=1, max_length=64)
    items: list[Pose] = Field(max_length=2000)


class Enrolment(BaseModel):
    participant_id: str | None = Field(default=None, pattern=r"^P[0-9]{3,6}$")


def load_stimuli(folder: Path) -> tuple[list[tuple[str, str]], dict, str]:
    """Conditions, the manifest and its hash, after checking every file against the manifest."""
    from stimuli.build import check_set

    problems = check_set(folder)
    if problems:
        raise InputError(
            f"the stimulus set fails its manifest ({len(problems)} problems, first: {problems[0]})",
            str(folder),
        )
    manifest = json.loads((folder / "manifest.json").read_text())
    conditions = [
        (ph["id"], m) for ph in manifest["phrases"] if not ph.get("practice") for m in manifest["methods"]
    ]
    digest = hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()
    return conditions, manifest, digest


def create_app(
    data: str | Path,
    stimuli: str | Path,
    protocol_path: str | Path | None = None,
    experimenter_token: str | None = None,
) -> FastAPI:
    data, stimuli = Path(data), Path(stimuli)
    protocol = load_protocol(protocol_path)
    conditions, manifest, stimuli_sha = load_stimuli(stimuli)
    store = Store(data)
    study = Study(protocol, store, conditions, stimuli_sha)
    token = experimenter_token or secrets.token_urlsafe(18)
    (data / "study.json").write_text(
        json.dumps(
            {
                "protocol": str(Path(protocol.source).resolve()),
                "stimuli": str(stimuli.resolve()),
                "conditions": conditions,
                "protocol_sha256": protocol.sha256,
                "stimuli_sha256": stimuli_sha,
            },
            indent=1,
        )
    )
    files = {}  # (phrase, method) or the practice's id -> its files
    for ph in manifest["phrases"]:
        for m, f in ph["methods"].items():
            files[(ph["id"], m)] = {"audio": ph["audio"], "clip": f["clip"]}
            if ph.get("practice"):  # the practice trial shows the first method, as the export records
                files.setdefault(f"practice-{ph['id']}", files[(ph["id"], m)])

    app = FastAPI(title="lipsync study", version="1")
    app.state.study, app.state.experimenter_token = study, token

    @app.exception_handler(StudyError)
    async def study_error(_: Request, e: StudyError):
        return JSONResponse({"detail": str(e)}, status_code=e.status)

    async def participant_token(authorization: str | None = Header(default=None)) -> str:
        if not authorization or not authorization.startswith("Bearer "):
            raise HTTPException(401, "missing session token")
        return authorization[7:]

    async def experimenter(authorization: str | None = Header(default=None)) -> None:
        if authorization != f"Bearer {token}":
            raise HTTPException(403, "experimenter token required")

    # The session calls are async on purpose: each is a short SQLite transaction, and running
    # them on the event loop instead of a thread pool doubles throughput.
    @app.get("/api/session/next")
    async def session_next(t: str = Depends(participant_token)) -> dict:
        pos = study.position(t)
        u = pos.pop("unit")
        head = {"unit": None, "kind": "done", "payload": {}} if u is None else {
            "unit": u.name, "kind": u.kind, "payload": u.payload}
        return head | pos

    @app.post("/api/session/submit")
    async def session_submit(s: Submission, t: str = Depends(participant_token)) -> dict:
        return study.submit(t, s.submission_id, s.unit, s.answer)

    def store_batch(t: str, table: str, rows) -> dict:
        pid = study.participant(t)["participant_id"]
        rows = [(pid, *r) for r in rows]
        if rows:
            with store.transaction() as db:
                db.executemany(f"INSERT INTO {table} VALUES ({','.join('?' * len(rows[0]))})", rows)
        return {"ok": True, "stored": len(rows)}

    @app.post("/api/session/events")
    def session_events(b: Events, t: str = Depends(participant_token)) -> dict:
        return store_batch(t, "events", [(b.unit, e.kind, e.t, json.dumps(e.data), now()) for e in b.items])

    @app.post("/api/session/poses")
    def session_poses(b: Poses, t: str = Depends(participant_token)) -> dict:
        return store_batch(
            t,
            "poses",
            [(b.unit, p.t, json.dumps(p.head), json.dumps(p.left), json.dumps(p.right)) for p in b.items],
        )

    @app.get("/api/stimulus/{key}/{kind}")
    def stimulus(key: str, kind: str, t: str = Depends(participant_token)):
        p = study.participant(t)
        # only the ids this participant was given resolve: another's, or a guess, is a 404
        entry = files.get(key) if key.startswith("practice-") else files.get(
            study.stimulus_of(p["participant_id"], key))
        if entry is None or kind not in entry:
            raise HTTPException(404, "no such stimulus")
        if kind == "clip":  # blinded: the method's name and the solver's notes stay on the server
            clip = json.loads((stimuli / entry["clip"]).read_text())
            clip["method"], clip["meta"] = key, {}
            return JSONResponse(clip)
        return FileResponse(stimuli / entry[kind])

    @app.get("/api/character")
    def character(t: str = Depends(participant_token)):
        study.participant(t)
        return FileResponse(stimuli / "character.glb", media_type="model/gltf-binary")

    @app.get("/api/rig")
    def rig_table() -> dict:
        """Which two blendshapes each signed rig parameter drives (the client splits curves)."""
        from lipsync_core import rig

        return {"parameters": rig.blendshape_table()}

    @app.post("/api/participants", dependencies=[Depends(experimenter)])
    def enrol(e: Enrolment) -> dict:
        return study.enrol(e.participant_id)

    @app.get("/api/participants", dependencies=[Depends(experimenter)])
    def progress() -> list[dict]:
        out = []
        for p in store.query("SELECT * FROM participants ORDER BY enrolment_index"):
            p = dict(p)
            units = study.units(p)
            done = study.store.done_units(p["participant_id"])
            out.append(
                {
                    "participant_id": p["participant_id"],
                    "done": sum(u.name in done for u in units),
                    "total": len(units),
                    "started_at": p["started_at"],
                    "finished_at": p["finished_at"],
                }
            )
        return out

    @app.get("/api/export", dependencies=[Depends(experimenter)])
    def export() -> Response:
        import tempfile

        from study_app.export import write_export

        with tempfile.TemporaryDirectory() as tmp:
            write_export(study, tmp)
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
                for p in sorted(Path(tmp).iterdir()):
                    z.write(p, p.name)
        return Response(
            buf.getvalue(),
            media_type="application/zip",
            headers={"Content-Disposition": "attachment; filename=study-export.zip"},
        )

    dashboard_html = (Path(__file__).parent / "web" / "dashboard.html").read_text(encoding="utf-8")

    @app.get("/dashboard", response_class=HTMLResponse)
    def dashboard() -> str:
        return dashboard_html

    serve_bundle(app, "study", "index.html", "the study client")  # the participant's page

    return app
