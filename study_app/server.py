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
from typing import Annotated

from fastapi import Depends, FastAPI, Header, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from lipsync_core.errors import InputError
from study_app.bundle import serve_bundle
from study_app.gate import Gate
from study_app.protocol import load_protocol
from study_app.sessions import Study, StudyError
from study_app.store import Store, now

# Numbers are JSON numbers: finite, and never booleans (pydantic's lax mode would take true as 1).
Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Id = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:-]+$")]
EVENT_DATA_MAX = 2048  # bytes of one event's data, as JSON


class Closed(BaseModel):
    model_config = ConfigDict(extra="forbid")  # an unknown field is a 422, not silently dropped


class Submission(Closed):
    submission_id: Id
    unit: str = Field(min_length=1, max_length=64)
    answer: dict  # its shape depends on the unit: study_app/answers.py checks it


class Event(Closed):
    kind: str = Field(pattern=r"^[a-z][a-z0-9_]{0,31}$")
    t: Number | None = None  # client clock, s
    data: dict = Field(default_factory=dict)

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
            422: "the body or an answer breaks its schema"}
    return {c: {"model": Problem, "description": text[c]} for c in codes}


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
    try:  # a set the protocol cannot order is refused now, not as a 500 at the first enrolment
        from study_app.design import trial_order

        trial_order(conditions, protocol.scheme, 0, 0)
    except ValueError as e:
        raise InputError(f"{e} ({len(conditions)} trials over {len({p for p, _ in conditions})} "
                         f"phrases; {protocol.scheme} ordering)", str(stimuli)) from None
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
            files[(ph["id"], m)] = {"audio": ph["audio"], "clip": f["clip"]} | (
                {"weights": f["weights"]} if "weights" in f else {})
            if ph.get("practice"):  # the practice trial shows the first method, as the export records
                files.setdefault(f"practice-{ph['id']}", files[(ph["id"], m)])

    app = FastAPI(title="lipsync study", version="1")
    app.state.study, app.state.experimenter_token = study, token
    # Authenticate and bound each request before its body is read (study_app/gate.py).
    app.add_middleware(Gate, study=study, experimenter_token=token)

    @app.exception_handler(StudyError)
    async def study_error(_: Request, e: StudyError):
        return JSONResponse({"detail": str(e)}, status_code=e.status)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, e: RequestValidationError):
        # Where and what, without echoing the input: a NaN or a 20 kB string has no place in
        # the answer (and NaN cannot be written as JSON at all).
        detail = "; ".join(f"{'.'.join(str(x) for x in err['loc'])}: {err['msg']}" for err in e.errors()[:5])
        return JSONResponse({"detail": detail}, status_code=422)

    async def participant_token(authorization: str | None = Header(default=None)) -> str:
        if not authorization or not authorization.startswith("Bearer "):
            raise HTTPException(401, "missing session token")
        return authorization[7:]

    async def experimenter(authorization: str | None = Header(default=None)) -> None:
        if authorization != f"Bearer {token}":
            raise HTTPException(403, "experimenter token required")

    # The session calls are async on purpose: each is a short SQLite transaction, and running
    # them on the event loop instead of a thread pool doubles throughput.
    @app.get("/api/session/next", responses=problems(401))
    async def session_next(t: str = Depends(participant_token)) -> dict:
        pos = study.position(t)
        u = pos.pop("unit")
        head = {"unit": None, "kind": "done", "payload": {"message": study.message("done")}} if u is None \
            else {"unit": u.name, "kind": u.kind, "payload": u.payload}
        return head | pos

    @app.post("/api/session/submit", responses=problems(401, 404, 409, 413, 422))
    async def session_submit(s: Submission, t: str = Depends(participant_token)) -> dict:
        return study.submit(t, s.submission_id, s.unit, s.answer)

    @app.post("/api/session/events", responses=problems(401, 409, 413, 422))
    async def session_events(b: Events, t: str = Depends(participant_token)) -> dict:
        return study.store_batch(t, b.batch_id, "events", [
            (b.unit, e.kind, e.t, json.dumps(e.data), now()) for e in b.items])

    @app.post("/api/session/poses", responses=problems(401, 409, 413, 422))
    async def session_poses(b: Poses, t: str = Depends(participant_token)) -> dict:
        return study.store_batch(t, b.batch_id, "poses", [
            (b.unit, p.t, json.dumps(p.head), json.dumps(p.left), json.dumps(p.right)) for p in b.items])

    binary = {"application/json": {"schema": {"description": "the clip (lipsync.clip JSON)"}},
              "audio/wav": {"schema": {"type": "string", "format": "binary"}}}

    @app.get("/api/stimulus/{key}/{kind}", responses={200: {"content": binary}, **problems(401, 404)})
    def stimulus(key: str, kind: str, t: str = Depends(participant_token)):
        p = study.participant(t)
        # only the ids this participant was given resolve: another's, or a guess, is a 404
        entry = files.get(key) if key.startswith("practice-") else files.get(
            study.stimulus_of(p["participant_id"], key))
        if entry is None or kind not in entry:
            raise HTTPException(404, "no such stimulus")
        if kind == "clip":  # blinded: the method's name and the solver's notes stay on the server
            clip = json.loads((stimuli / entry["clip"]).read_text())
            # ... all but where an expressive clip's gaze was aimed: the client re-aims it at
            # the participant (its channels already show the layer; this adds nothing)
            listener = (clip.get("meta") or {}).get("expressive", {}).get("listener")
            clip["method"], clip["meta"] = key, ({"listener": listener} if listener else {})
            return JSONResponse(clip)
        if kind == "weights":  # the avatar's weights: no method or solver in them (avatar_weights)
            return FileResponse(stimuli / entry[kind], media_type="application/json")
        return FileResponse(stimuli / entry[kind], media_type="audio/wav")

    glb = {"model/gltf-binary": {"schema": {"type": "string", "format": "binary"}}}

    @app.get("/api/character", response_class=FileResponse,
             responses={200: {"content": glb}, **problems(401)})
    def character(t: str = Depends(participant_token)):
        study.participant(t)
        return FileResponse(stimuli / "character.glb", media_type="model/gltf-binary")

    # What the client needs to place and drive the set's character: our head (driven by the
    # clip through /api/rig), or the user's avatar (driven by each stimulus's weights file).
    face = manifest.get("character") or {"kind": "head"}
    face = {k: face[k] for k in ("kind", "convention", "weights_fps", "placement") if k in face}

    @app.get("/api/character/info", responses=problems(401))
    def character_info(t: str = Depends(participant_token)) -> dict:
        study.participant(t)
        return face

    @app.get("/api/rig")
    def rig_table() -> dict:
        """How a clip drives our head: the blendshapes each signed rig parameter drives (the
        client splits curves), the face channels' targets, the channels that turn nodes."""
        from stimuli.character import client_rig

        return client_rig()

    @app.post("/api/participants", dependencies=[Depends(experimenter)], responses=problems(403, 409, 422))
    async def enrol(e: Enrolment) -> dict:  # on the loop like the session calls: no thread-pool queue
        return study.enrol(e.participant_id)

    @app.post("/api/participants/{participant_id}/token", dependencies=[Depends(experimenter)],
              responses=problems(403, 404))
    async def reissue(participant_id: str) -> dict:
        """A new link for a participant (the old token stops working); the session resumes."""
        return study.reissue_token(participant_id)

    @app.get("/api/participants", dependencies=[Depends(experimenter)], responses=problems(403))
    async def progress() -> list[dict]:
        return study.progress()

    zipped = {"application/zip": {"schema": {"type": "string", "format": "binary"}}}

    @app.get("/api/export", dependencies=[Depends(experimenter)], response_class=Response,
             responses={200: {"content": zipped}, **problems(403)})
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
