"""The study server (FastAPI): participants' sessions, the experimenter's calls, stimuli by
opaque id. Routes only; the state machine lives in `study_app.sessions`.

Participant calls carry their session token (``Authorization: Bearer ...``); experimenter calls
the experimenter token printed at start. Stimuli are served by opaque ids from the stimulus
set's manifest, never by path, so no request can reach another file, and as frames of one
layout (`study_app.served`), so nothing the page receives tells a trial's method. A write the
disk refuses is answered 503 with its reason and ``Retry-After``: the study pauses, it does not
fail, and the client retries until the disk takes the answer.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import re
import secrets
import sqlite3
import zipfile
from pathlib import Path
from typing import Annotated

from fastapi import Depends, FastAPI, Header, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from lipsync_core.errors import InputError
from study_app.bundle import serve_bundle
from study_app.design import trial_order
from study_app.folder import check_folder, fix_study
from study_app.gate import Gate, paused_body
from study_app.protocol import load_protocol
from study_app.served import Served
from study_app.sessions import Study, StudyError
from study_app.store import RETRY_AFTER, StorageError, Store, storage_fault

# Numbers are JSON numbers: finite, and never booleans (pydantic's lax mode would take true as 1).
Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Id = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:-]+$")]
EVENT_DATA_MAX = 2048  # bytes of one event's data, as JSON
#: The built bundle's files the participant's page loads, and the tests' page (the same page with
#: the bridge the browser tests read the client through); the editor's are not served here.
CLIENT_FILES = ("index.html", "client.js", "client.js.map", "client.css", "test.html", "bridge.js",
                "bridge.js.map")
FRAMES_DOC = ("little-endian float32 frames, one row per frame at the layout's fps, one column per "
              "channel of /api/character/info's frames layout; every stimulus of a phrase the same size")


class Closed(BaseModel):
    model_config = ConfigDict(extra="forbid")  # an unknown field is a 422, not silently dropped


class Submission(Closed):
    submission_id: Id
    unit: str = Field(min_length=1, max_length=64)
    answer: dict  # its shape depends on the unit: study_app/answers.py checks it


class Event(Closed):
    kind: str = Field(pattern=r"^[a-z][a-z0-9_]{0,31}$")
    t: Number | None = None  # client clock, s
    data: dict = Field(default_factory=dict, description=f"at most {EVENT_DATA_MAX} bytes as JSON")

    @field_validator("data")
    @classmethod
    def small(cls, v: dict) -> dict:
        if len(json.dumps(v, allow_nan=False)) > EVENT_DATA_MAX:
            raise ValueError(f"an event's data is at most {EVENT_DATA_MAX} bytes of JSON")
        return v


Pose7 = Annotated[list[Number], Field(min_length=7, max_length=7)]  # position xyz, quaternion xyzw


class Pose(Closed):
    t: Number  # s on the client's clock
    head: Pose7 | None = None
    left: Pose7 | None = None
    right: Pose7 | None = None


class Events(Closed):
    batch_id: Id  # client-made, kept across retries: a batch is stored once
    unit: str = Field(min_length=1, max_length=64)
    items: list[Event] = Field(max_length=500)


class Poses(Closed):
    batch_id: Id
    unit: str = Field(min_length=1, max_length=64)
    items: list[Pose] = Field(max_length=1000)


class Enrolment(Closed):
    participant_id: str | None = Field(default=None, pattern=r"^P[0-9]{3,6}$")
    request_id: Id | None = Field(default=None, description="client-made, kept across retries: "
                                  "the same id returns the same participant and link")


class Problem(BaseModel):
    detail: str | list


def problems(*codes: int) -> dict:
    """OpenAPI entries for the error answers a route gives."""
    text = {400: "a malformed request (bad Content-Length)",
            401: "no or an unknown session token",
            403: "the experimenter token is required",
            404: "no such step, stimulus or participant",
            409: "out of order, already answered, an id reused for something else, or not played",
            413: "the body is over the route's limit (see docs/study.md)",
            422: "the body or an answer breaks its schema",
            503: "the study is paused: the disk refused the write (full, read-only, I/O error); "
                 "nothing of the request was stored, retry after Retry-After seconds"}
    return {c: {"model": Problem, "description": text[c]} for c in codes}


def inline_script_hashes(html: str) -> tuple[str, ...]:
    """The CSP hashes ('sha256-...' without the quotes) of a page's inline scripts."""
    return tuple(base64.b64encode(hashlib.sha256(m.encode()).digest()).decode()
                 for m in re.findall(r"<script[^>]*>(.*?)</script>", html, flags=re.S))


def paused(e: StorageError) -> JSONResponse:
    """A disk fault as the client and the dashboard read it."""
    return JSONResponse(paused_body(e), status_code=503, headers={"Retry-After": str(RETRY_AFTER)})


def load_stimuli(folder: Path) -> tuple[list[tuple[str, str]], dict, str]:
    """Conditions, the manifest and its hash, after checking every file against the manifest."""
    from stimuli.build import check_set  # off start-up: 58 ms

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
    allowed_hosts: list[str] | None = None,
) -> FastAPI:
    """The study server's app on data folder ``data`` (made if missing, refused if it cannot be
    written) for the set ``stimuli``. ``allowed_hosts``: the Host names answered (None: any,
    for in-process clients); the caller holds the folder's lock (`study_app.folder`)."""
    data, stimuli = Path(data), Path(stimuli)
    study, store, manifest = open_study_store(data, stimuli, protocol_path)
    token = experimenter_token or secrets.token_urlsafe(18)
    app = FastAPI(title="lipsync study", version="1",
                  description="The A/B study's participant and experimenter calls (docs/study.md).")
    app.state.study, app.state.experimenter_token = study, token
    # Authenticate and bound each request before its body is read, answer the methods a path
    # takes, and put the security headers on every answer (study_app/gate.py).
    dashboard_html = (Path(__file__).parent / "web" / "dashboard.html").read_text(encoding="utf-8")
    app.add_middleware(Gate, study=study, experimenter_token=token, router=app.router,
                       allowed_hosts=allowed_hosts, script_hashes=inline_script_hashes(dashboard_html))
    add_error_answers(app)
    add_participant_routes(app, study, Served(stimuli, manifest), stimuli, manifest)
    add_experimenter_routes(app, study, store, experimenter_check(token))

    @app.get("/dashboard", response_class=HTMLResponse, responses=problems(400))
    def dashboard() -> str:
        return dashboard_html

    # the participant's page, and only its files: the editor is served where the editor runs
    serve_bundle(app, "study", "index.html", "the study client", CLIENT_FILES)
    return app


def open_study_store(data: Path, stimuli: Path, protocol_path: str | Path | None
                     ) -> tuple[Study, Store, dict]:
    """The study on its folder: the protocol and the set checked against each other and against
    what the folder recorded at its first start (`study_app.folder.fix_study`)."""
    protocol = load_protocol(protocol_path)
    conditions, manifest, stimuli_sha = load_stimuli(stimuli)
    try:  # a set the protocol cannot order is refused now, not as a 500 at the first enrolment
        trial_order(conditions, protocol.scheme, 0, 0)
    except ValueError as e:
        raise InputError(f"{e} ({len(conditions)} trials over {len({p for p, _ in conditions})} "
                         f"phrases; {protocol.scheme} ordering)", str(stimuli)) from None
    check_folder(data)
    try:
        store = Store(data)
    except (sqlite3.Error, StorageError) as e:
        fault = storage_fault(e)
        raise InputError(f"cannot open the study's store ({fault or e})",
                         str(data / "study.sqlite")) from None
    fix_study(store, data, protocol, stimuli, stimuli_sha, conditions)
    return Study(protocol, store, conditions, stimuli_sha), store, manifest


def add_error_answers(app: FastAPI) -> None:
    """A study's refusals, a storage fault (503, paused) and invalid input (422) as JSON."""

    @app.exception_handler(StudyError)
    async def study_error(_: Request, e: StudyError):
        return JSONResponse({"detail": str(e)}, status_code=e.status)

    @app.exception_handler(StorageError)
    async def storage_error(_: Request, e: StorageError):
        return paused(e)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, e: RequestValidationError):
        # Where and what, without echoing the input: a NaN or a 20 kB string has no place in
        # the answer (and NaN cannot be written as JSON at all).
        detail = "; ".join(f"{'.'.join(str(x) for x in err['loc'])}: {err['msg']}" for err in e.errors()[:5])
        return JSONResponse({"detail": detail}, status_code=422)


async def participant_token(authorization: str | None = Header(default=None)) -> str:
    """The session token of a participant's call (``Authorization: Bearer TOKEN``)."""
    if not authorization or not authorization.startswith("Bearer "):
        raise HTTPException(401, "missing session token")
    return authorization[7:]


def experimenter_check(token: str):
    """The dependency that admits the experimenter's calls only."""

    async def experimenter(authorization: str | None = Header(default=None)) -> None:
        if authorization != f"Bearer {token}":
            raise HTTPException(403, "experimenter token required")

    return experimenter


def add_participant_routes(app: FastAPI, study: Study, served: Served, stimuli: Path,
                           manifest: dict) -> None:
    """A participant's calls: the session (next unit, submit, telemetry) and what the page
    plays (stimuli by opaque id, the character, its layout, the rig)."""
    # The session calls are async on purpose: each is a short SQLite transaction, and running
    # them on the event loop instead of a thread pool doubles throughput.
    @app.get("/api/session/next", responses=problems(400, 401, 503))
    async def session_next(t: str = Depends(participant_token)) -> dict:
        pos = study.position(t)
        u = pos.pop("unit")
        head = {"unit": None, "kind": "done", "payload": {"message": study.message("done")}} if u is None \
            else {"unit": u.name, "kind": u.kind, "payload": u.payload}
        return head | pos

    @app.post("/api/session/submit", responses=problems(400, 401, 404, 409, 413, 422, 503))
    async def session_submit(s: Submission, t: str = Depends(participant_token)) -> dict:
        return study.submit(t, s.submission_id, s.unit, s.answer)

    @app.post("/api/session/events", responses=problems(400, 401, 409, 413, 422, 503))
    async def session_events(b: Events, t: str = Depends(participant_token)) -> dict:
        return study.store_batch(t, b.batch_id, "events", [
            (b.unit, e.kind, e.t, json.dumps(e.data, sort_keys=True)) for e in b.items])

    @app.post("/api/session/poses", responses=problems(400, 401, 409, 413, 422, 503))
    async def session_poses(b: Poses, t: str = Depends(participant_token)) -> dict:
        return study.store_batch(t, b.batch_id, "poses", [
            (b.unit, p.t, json.dumps(p.head), json.dumps(p.left), json.dumps(p.right)) for p in b.items])

    binary = {"application/octet-stream": {"schema": {"type": "string", "format": "binary",
                                                      "description": FRAMES_DOC}},
              "audio/wav": {"schema": {"type": "string", "format": "binary"}}}
    plain = {"Cache-Control": "no-store"}  # no ETag, no Last-Modified: nothing of the file's history

    @app.get("/api/stimulus/{key}/{kind}", responses={200: {"content": binary}, **problems(400, 401, 404)})
    async def stimulus(key: str, kind: str, t: str = Depends(participant_token)) -> Response:
        """A stimulus by the opaque id the participant was given: ``frames`` (the face's
        frames on the layout `/api/character/info` gives) or ``audio`` (wav)."""
        p = study.participant(t)
        # only the ids this participant was given resolve: another's, or a guess, is a 404
        given = study.stimulus_of(p["participant_id"], key)
        found = served.of(*given) if given else None
        if found is None or kind not in ("frames", "audio"):
            raise HTTPException(404, "no such stimulus")
        frames, audio = found
        if kind == "frames":
            return Response(frames, media_type="application/octet-stream", headers=plain)
        return Response(audio, media_type="audio/wav", headers=plain)

    glb = {"model/gltf-binary": {"schema": {"type": "string", "format": "binary"}}}

    @app.get("/api/character", response_class=FileResponse,
             responses={200: {"content": glb}, **problems(400, 401)})
    def character(t: str = Depends(participant_token)):
        study.participant(t)
        return FileResponse(stimuli / "character.glb", media_type="model/gltf-binary")

    # What the client needs to place and drive the set's character (our head through /api/rig,
    # or the user's avatar's own morph targets) and to read every stimulus's frames.
    face = manifest.get("character") or {"kind": "head"}
    face = {k: face[k] for k in ("kind", "convention", "placement") if k in face}
    face |= {"frames": served.layout.to_json(), "listener": served.listener}

    @app.get("/api/character/info", responses=problems(400, 401))
    def character_info(t: str = Depends(participant_token)) -> dict:
        study.participant(t)
        return face

    @app.get("/api/rig", responses=problems(400))
    def rig_table() -> dict:
        """How a clip drives our head: the blendshapes each signed rig parameter drives (the
        client splits curves), the face channels' targets, the channels that turn nodes."""
        from stimuli.character import client_rig  # off start-up: 16 ms

        return client_rig()


def add_experimenter_routes(app: FastAPI, study: Study, store: Store, experimenter) -> None:
    """The experimenter's calls: enrolment, new links, the store's health, progress, the export."""

    @app.post("/api/participants", dependencies=[Depends(experimenter)],
              responses=problems(400, 403, 409, 413, 422, 503))
    async def enrol(e: Enrolment | None = None) -> dict:  # on the loop: no thread-pool queue
        """Enrol a participant. The body is optional; a ``request_id`` makes a retry return
        the same participant and link."""
        e = e or Enrolment()
        return study.enrol(e.participant_id, e.request_id)

    @app.post("/api/participants/{participant_id}/token", dependencies=[Depends(experimenter)],
              responses=problems(400, 403, 404, 503))
    async def reissue(participant_id: str) -> dict:
        """A new link for a participant (the old token stops working); the session resumes."""
        return study.reissue_token(participant_id)

    @app.get("/api/health", dependencies=[Depends(experimenter)], responses=problems(400, 403))
    async def health() -> dict:
        """The store's state for the dashboard: ``ok``, or the disk's last refusal (since when,
        why) until a write succeeds again."""
        f = store.fault
        return {"storage": "ok"} if f is None else {
            "storage": "paused", "reason": f.reason, "detail": f.detail, "since": store.fault_since}

    @app.get("/api/participants", dependencies=[Depends(experimenter)], responses=problems(400, 403, 503))
    async def progress() -> list[dict]:
        return study.progress()

    zipped = {"application/zip": {"schema": {"type": "string", "format": "binary"}}}

    @app.get("/api/export", dependencies=[Depends(experimenter)], response_class=Response,
             responses={200: {"content": zipped}, **problems(400, 403, 503)})
    def export() -> Response:
        import tempfile

        from study_app.export import write_export  # off start-up: 209 ms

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
