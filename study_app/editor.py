"""`lipsync edit`: the viseme tagging editor's server (FastAPI, 127.0.0.1 only).

The page (study_app/web/editor/) edits a tag track; every edit posts the whole track to
``/api/edit/solve`` and redraws the curves it gets back. Saving writes the tags file atomically
and keeps the previous version as ``NAME.bak.json``. Exports go through the same functions as
`lipsync animate`, `lipsync export` and `lipsync render`.
"""

from __future__ import annotations

import functools
import json
import math
import shutil
import time
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from pydantic import BaseModel, Field

from lipsync_core.constraint_checks import check_constraints
from lipsync_core.curves import segment_peak_speed
from lipsync_core.errors import InputError
from lipsync_core.expressive import animate_expressive, style_names
from lipsync_core.methods import METHODS, SolverOptions, animate
from lipsync_core.speech.audio import read_audio, to_mono
from lipsync_core.tags import parse_tags_json, read_tags, write_tags
from lipsync_core.visemes import VisemeSet, load_visemes
from study_app.bundle import serve_bundle


class Layer(BaseModel):
    """The expressive layer over the method (`lipsync animate --expressive`), driven by the
    editor's recording: its style and the seed of its random parts."""

    expressive: bool = False
    style: str | None = None
    seed: int = Field(default=0, ge=0, le=2**31 - 1)


class Solve(Layer):
    tags: dict
    methods: list[str] = Field(default_factory=lambda: ["constraint"], min_length=1, max_length=3)
    max_velocity: float | None = Field(default=None, gt=0)
    velocity_mode: str = "contact"


class Save(BaseModel):
    tags: dict


class AutoTag(BaseModel):
    text: str = Field(min_length=1, max_length=5000)


class Export(Layer):
    tags: dict
    method: str = "constraint"
    kind: str = Field(pattern="^(clip|glb|mp4)$")
    max_velocity: float | None = Field(default=None, gt=0)
    velocity_mode: str = "contact"


def velocity_limited(clip, limit: float) -> list[dict]:
    """Segments whose peak speed reaches the max-velocity limit (within 0.5 %): where the pass
    bounded the motion, for the page to shade."""
    out = []
    for name, curve in clip.curves.items():
        if len(curve) < 2:
            continue
        peak = segment_peak_speed(curve)
        for i in np.flatnonzero(peak >= 0.995 * limit):
            out.append({"parameter": name, "start": float(curve.t[i]), "end": float(curve.t[i + 1])})
    return out


def layered_clip(track, method: str, visemes: VisemeSet, opts: SolverOptions, layer: Layer,
                 voice: tuple[np.ndarray, int] | None):
    """``method``'s clip, with the expressive layer when ``layer`` asks for it (``voice``: the
    recording, mono, and its rate, driving effort and prosody)."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r} (one of {', '.join(METHODS)})", "methods")
    if not layer.expressive:
        return animate(track, method, visemes, opts)

    if layer.style is not None and layer.style not in style_names():
        raise InputError(f"unknown style {layer.style!r} (one of {', '.join(style_names())})", "style")
    audio, rate = voice if voice is not None else (None, None)
    return animate_expressive(track, method, visemes, opts, audio, rate, layer.style, layer.seed)


def solve_payload(track, visemes: VisemeSet, methods: list[str], max_velocity: float | None,
                  velocity_mode: str, face=None, layer: Layer | None = None,
                  voice: tuple[np.ndarray, int] | None = None) -> dict:
    """Every requested method's clip (Hermite keys: the page evaluates them per pixel), its
    constraint violations and its velocity-limited spans; with ``face`` (a user's avatar,
    `stimuli.avatars.face.AvatarFace`) also the avatar's weights, as a stimulus set has them;
    with ``layer`` the expressive layer (`layered_clip`)."""
    opts = SolverOptions(max_velocity=max_velocity or math.inf, velocity_mode=velocity_mode)
    out = {}
    for m in methods:
        clip = layered_clip(track, m, visemes, opts, layer or Layer(), voice)
        check = check_constraints(clip.curves, track, visemes)
        out[m] = {
            "clip": clip.to_json() | {"meta": {}},
            "violations": check.summary(limit=500)["violations"],
            "checked": check.checked,
            "limited": velocity_limited(clip, max_velocity) if max_velocity else [],
        }
        if face is not None:
            from stimuli.avatars.weights import weights_document  # off start-up: 56 ms

            out[m]["weights"] = weights_document(clip, face)
    return {"methods": out}


def _avatar(character, retarget, convention=None) -> tuple[object, dict]:
    """The preview's character: our head (driven by the clip's blendshapes), or a user's avatar
    (driven by weights retargeted here, `stimuli.avatars.weights`) and where its face is."""
    if retarget is not None and convention is not None:
        raise InputError("give --retarget or --convention, not both (a table drives names of its own)",
                         "--convention")
    if character is None:
        if retarget is not None:
            raise InputError("--retarget needs --character (the avatar it drives)", "--retarget")
        if convention is not None:
            raise InputError("--convention needs --character (the avatar it drives)", "--convention")
        return None, {"kind": "head"}
    from stimuli.avatars.face import AvatarFace  # off start-up: 49 ms
    from stimuli.avatars.render import placement
    from stimuli.avatars.retarget import load_table

    face = AvatarFace.open(character, load_table(retarget) if retarget else convention)
    if face.kind == "lipsync":  # our own rig's names: the clip drives it directly
        return None, {"kind": "head"}
    return face, {"kind": "avatar", "convention": face.kind, "placement": placement(face)}


class EditSession:
    """One `lipsync edit` session: the recording, the tags file it edits, the viseme set, and
    the character the preview shows (our head, or the user's avatar as ``face``)."""

    def __init__(self, audio: Path, tags_path: Path, text: str | None, visemes: VisemeSet,
                 character: str | Path | None, cache: Path, face, face_info: dict):
        self.audio, self.tags_path, self.text, self.visemes = audio, tags_path, text, visemes
        self.character, self.cache, self.face, self.face_info = character, cache, face, face_info
        self.samples, self.sr = read_audio(audio)
        self.duration = len(self.samples) / self.sr

    @functools.cached_property
    def voice(self) -> tuple[np.ndarray, int]:
        """The recording as the expressive layer reads it (loudness and pitch), made on its first
        use: resampling other rates imports scipy.signal (~1 s), which no plain edit needs."""
        return to_mono(self.samples, self.sr, 16000), 16000

    def state(self) -> dict:
        state = {"audio": self.audio.name, "duration": self.duration, "tags_path": str(self.tags_path),
                 "text": self.text or "", "visemes": list(self.visemes.visemes), "methods": list(METHODS),
                 "tags": None, "error": None, "styles": list(style_names())}
        if self.tags_path.exists():
            try:
                state["tags"] = read_tags(self.tags_path, self.visemes).to_json()
            except InputError as e:  # shown on the page, not a blank one
                state["error"] = str(e)
        return state

    def character_glb(self) -> Path:
        """--character, or `lipsync character`'s head (the human), made once into the cache folder."""
        path = Path(self.character) if self.character else self.cache / "human.glb"
        if not path.exists():
            from stimuli.export import write_character  # off start-up: 27 ms
            from stimuli.heads import build_head  # off start-up: 17 ms

            write_character(path, build_head("human"))
        return path

    def parse(self, doc: dict):
        return parse_tags_json(doc, "the edited tags", self.visemes)

    def save(self, doc: dict) -> dict:
        track = self.parse(doc)
        tags_path = self.tags_path
        backup = tags_path.with_name(tags_path.name.removesuffix(".json") + ".bak.json")
        if tags_path.exists():
            shutil.copy2(tags_path, backup)
        write_tags(tags_path, track)
        return {"saved": str(tags_path), "backup": str(backup) if backup.exists() else None,
                "tags": len(track.tags)}

    def export(self, e: Export) -> Path:
        """The edited line's clip, glb or video beside its tags file (`stimuli.pipeline`'s
        exports, as `lipsync animate`, `export` and `render` write them)."""
        from stimuli.exporters import EXPORTERS, export  # off start-up: 43 ms

        track = self.parse(e.tags)
        opts = SolverOptions(max_velocity=e.max_velocity or math.inf, velocity_mode=e.velocity_mode)
        clip = layered_clip(track, e.method, self.visemes, opts, e, self.voice if e.expressive else None)
        stem = self.tags_path.name.removesuffix(".json").removesuffix(".tags")
        out = self.tags_path.with_name(f"{stem}.{e.method}{EXPORTERS[e.kind].suffix}")
        retarget = self.face.retarget if self.face is not None else None
        # a user's file with the clip added, or our head with the recording named
        character = self.character if self.face is not None else (
            self.character_glb() if e.kind == "glb" else None)
        export(e.kind, clip, out, name=e.method, character=character, retarget=retarget,
               audio_name=self.audio.name, wav=self.audio, size=(1280, 720),
               avatar=self.character if self.face is not None else None)
        return out


def create_editor_app(audio: str | Path, tags_path: str | Path, text: str | None = None,
                      visemes_path: str | Path | None = None, character: str | Path | None = None,
                      cache: str | Path | None = None, retarget: str | Path | None = None,
                      convention: str | None = None) -> FastAPI:
    """`lipsync edit`'s app for the recording ``audio`` and the tags file it edits."""
    audio, tags_path = Path(audio), Path(tags_path)
    if not audio.is_file():
        raise InputError("no such audio file", str(audio))
    visemes = load_visemes(visemes_path)
    face, face_info = _avatar(character, retarget, convention)
    ed = EditSession(audio, tags_path, text, visemes, character,
                     Path(cache) if cache else tags_path.parent / ".lipsync-edit", face, face_info)
    app = FastAPI(title="lipsync edit", version="1")

    @app.exception_handler(InputError)
    async def input_error(_: Request, e: InputError):
        return JSONResponse({"detail": str(e)}, status_code=422)

    serve_bundle(app, "edit", "editor.html", "the editor",
                 ("editor.html", "editor.js", "editor.js.map", "editor.css"))
    add_file_routes(app, ed)
    add_edit_routes(app, ed)
    return app


def add_file_routes(app: FastAPI, ed: EditSession) -> None:
    """What the page loads: the session's state, the recording, the rig, the character."""

    @app.get("/api/edit/state")
    def state() -> dict:
        return ed.state()

    @app.get("/api/edit/audio")
    def audio_file() -> Response:
        return FileResponse(ed.audio)

    @app.get("/api/rig")
    def rig_table() -> dict:
        """How a clip drives our head: the blendshapes each signed rig parameter drives (the
        client splits curves), the face channels' targets, the channels that turn nodes."""
        from stimuli.character import client_rig  # off start-up: 28 ms

        return client_rig()

    @app.get("/api/edit/character")
    def character_file() -> Response:
        return FileResponse(ed.character_glb(), media_type="model/gltf-binary")

    @app.get("/api/edit/character/info")
    def character_info() -> dict:
        return ed.face_info


def add_edit_routes(app: FastAPI, ed: EditSession) -> None:
    """What the page asks of an edit: solve it, save it, tag it from the transcript, export it."""

    @app.post("/api/edit/solve")
    async def solve(s: Solve) -> Response:  # on the loop: a thread hop costs more than the solve
        t0 = time.perf_counter()
        out = solve_payload(ed.parse(s.tags), ed.visemes, s.methods, s.max_velocity, s.velocity_mode,
                            ed.face, s, ed.voice if s.expressive else None)
        out["solve_ms"] = (time.perf_counter() - t0) * 1000
        # Serialized here: FastAPI's encoder walks every float of the curves (~10 ms a line).
        return Response(json.dumps(out, separators=(",", ":")), media_type="application/json")

    @app.post("/api/edit/save")
    def save(s: Save) -> dict:
        return ed.save(s.tags)

    @app.post("/api/edit/autotag")
    def autotag(a: AutoTag) -> dict:
        from lipsync_core.speech.align import align_file  # off start-up: 40 ms

        result = align_file(ed.audio, a.text, None, ed.visemes)
        return {"tags": result.tags.to_json(), "oov": result.oov}

    @app.post("/api/edit/export")
    def export(e: Export) -> dict:
        return {"written": str(ed.export(e))}
