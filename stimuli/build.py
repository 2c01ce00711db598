"""The study's stimulus set, built reproducibly and incrementally from a spec (``paper.toml``).

Per phrase: its audio and tags (synthesized with exact timing, or a supplied recording aligned
to its transcript, or hand-corrected tags), shared by all methods. Per phrase and method: the
clip, a glb (the character with that animation), an mp4 preview and a curves plot. Once for the
set: the character. ``manifest.json`` lists every file with its SHA-256 and the hash of what it
was made from, so an unchanged input is not rebuilt and `check_set` can verify a set.

Bit-stable (identical across builds): wav, tags, clips, glbs, the character, the manifest's
entries for them. The mp4s and PNG plots are not promised bit-stable (encoder and font
rasteriser versions); their content is rebuilt from bit-stable inputs.
"""

from __future__ import annotations

import contextlib
import json
import platform
import shutil
import tomllib
from collections.abc import Callable
from dataclasses import replace
from importlib import metadata, resources
from pathlib import Path

import soundfile as sf

from lipsync_core import __version__
from lipsync_core.clip import read_clip, write_clip
from lipsync_core.errors import InputError
from lipsync_core.expressive.style import style_names
from lipsync_core.fileio import write_atomic, write_json
from lipsync_core.methods import METHODS
from lipsync_core.methods.auto_velocity import STEP as AUTO_STEP
from lipsync_core.methods.auto_velocity import WITH_PASS, lowest_keeping_limit
from lipsync_core.methods.options import SolverOptions
from lipsync_core.metrics import interval_rates
from lipsync_core.rig import PHYSICAL_MAX_VELOCITY
from lipsync_core.speech.audio import pad_wav
from lipsync_core.tags import read_tags, shifted, write_tags
from lipsync_core.toml_schema import ANY, check_keys
from lipsync_core.visemes import default_visemes
from stimuli import voice
from stimuli.avatars.face import AvatarFace
from stimuli.avatars.weights import FPS
from stimuli.export import write_character
from stimuli.exporters import export
from stimuli.heads import LEGACY, build_head
from stimuli.pipeline import align, code_sha, inputs_sha256, sha256_file, solve, speak, step_key
from stimuli.set_character import check_character, head_entry, is_avatar, manifest_entry, retarget_of

FORMAT = "lipsync.stimuli"
#: ``max_velocity = "auto"``: each phrase's own limit, per method.
AUTO = "auto"
SPEC_FORMAT = "lipsync.stimuli-spec"
BIT_STABLE = {"wav", "tags", "clip", "glb", "character", "weights"}
_PACKAGES = ("numpy", "scipy", "pyrender", "imageio-ffmpeg", "espeakng-loader", "pocketsphinx",
             "matplotlib")


def default_spec_path() -> Path:
    return Path(str(resources.files("stimuli").joinpath("paper.toml")))


_SOLVER_KEYS = ("max_velocity", "velocity_mode", "spans", "pause_threshold", "ramp")
#: The expressive layer per method (docs/expressive.md): on/off, its style and seed.
_EXPRESSIVE_KEYS = ("expressive", "style", "seed")
_OPTIONS = dict.fromkeys(_SOLVER_KEYS + _EXPRESSIVE_KEYS)
SPEC_KEYS = {
    "format": None, "version": None, "seed": None, "methods": None, "character": None, "retarget": None,
    "convention": None,
    "solver": {**_OPTIONS, ANY: {"method": None, **_OPTIONS}},
    "voice": voice.KEYS,
    "silence": {"lead_in": None, "tail": None},
    "render": {"size": None, "fps": None, "msaa": None},
    "phrases": [{"id": None, "text": None, "practice": None, "audio": None, "tags": None}],
}
#: Seconds of silence before and after every phrase (spec [silence]): the face rests neutral
#: there in every method, so nothing on screen before or after playback tells methods apart.
SILENCE = {"lead_in": 0.4, "tail": 0.4}


def method_options(spec: dict, method_id: str, src: str = "spec") -> tuple[str, SolverOptions]:
    """The solver and options of one of the spec's methods: ``[solver]``'s keys, overridden by
    those of its own ``[solver.ID]`` table. An id that is not a method's name (a variant, e.g.
    ``constraint_contact``) names its method there: ``method = "constraint"``."""
    solver = spec.get("solver", {})
    own = solver.get(method_id, {})
    where = f"solver.{method_id}"
    if not isinstance(own, dict):
        raise InputError("expected a table of solver options", src, where)
    shared = {k: v for k, v in solver.items() if not isinstance(v, dict)}
    keys = _SOLVER_KEYS + _EXPRESSIVE_KEYS
    for table, name in ((shared, "solver"), (own, where)):
        unknown = set(table) - set(keys) - ({"method"} if table is own else set())
        if unknown:
            raise InputError(f"unknown key(s) {', '.join(sorted(unknown))} (expected "
                             f"{', '.join(keys)}{', method' if table is own else ''})", src, name)
    method = own.get("method", method_id)
    if method not in METHODS:
        raise InputError(f"method {method_id!r} is not one of {', '.join(METHODS)}; a variant "
                         f"names its method in [solver.{method_id}] method = \"...\"", src, "methods")
    merged = {**shared, **{k: v for k, v in own.items() if k != "method"}}
    merged = {k: v for k, v in merged.items() if k not in _EXPRESSIVE_KEYS}
    if merged.get("max_velocity") == AUTO:  # chosen per phrase by the build (`auto_velocity`)
        merged["max_velocity"] = float("inf")
    try:
        opts = SolverOptions(max_velocity=float(merged.get("max_velocity", float("inf"))),
                             velocity_mode=merged.get("velocity_mode", "contact"),
                             spans=bool(merged.get("spans", True)),
                             pause_threshold=float(merged.get("pause_threshold",
                                                              SolverOptions.pause_threshold)),
                             ramp=float(merged.get("ramp", SolverOptions.ramp)))
    except (TypeError, ValueError) as e:
        raise InputError(str(e), src, where if own else "solver") from None
    return method, opts


def _solver_tables(spec: dict, method_id: str) -> tuple[dict, dict]:
    """A method's own ``[solver.ID]`` table (empty when it has none, or it is not a table) and
    the shared keys of ``[solver]``."""
    solver = spec.get("solver", {})
    own = solver.get(method_id, {})
    return (own if isinstance(own, dict) else {},
            {k: v for k, v in solver.items() if not isinstance(v, dict)})


def auto_velocity(spec: dict, method_id: str) -> bool:
    """Whether the spec asks for method ``method_id``'s limit per phrase (``max_velocity =
    "auto"`` in ``[solver]`` or its own table): the lowest that keeps the phrase's requirements
    (`lipsync_core.methods.auto_velocity`)."""
    own, shared = _solver_tables(spec, method_id)
    return {**shared, **own}.get("max_velocity") == AUTO


def expressive_options(spec: dict, method_id: str, src: str = "spec") -> dict | None:
    """The expressive layer's settings of one of the spec's methods (``expressive = true`` in
    ``[solver]`` or ``[solver.ID]``, with ``style`` and ``seed``), or None where it is off."""
    own, shared = _solver_tables(spec, method_id)
    merged = {**shared, **own}
    where = f"solver.{method_id}" if any(k in own for k in _EXPRESSIVE_KEYS) else "solver"
    on = merged.get("expressive", False)
    if not isinstance(on, bool):
        raise InputError(f"expressive must be true or false, got {on!r}", src, f"{where}.expressive")
    style, seed = merged.get("style"), merged.get("seed", 0)
    if (style is not None or "seed" in merged) and not on:
        raise InputError("style and seed apply with expressive = true", src, where)
    if not on:
        return None
    if style is not None and style not in style_names():
        raise InputError(f"unknown style {style!r} (expected one of {', '.join(style_names())})",
                         src, f"{where}.style")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InputError(f"seed must be an integer, got {seed!r}", src, f"{where}.seed")
    return {"style": style, "seed": seed}


def load_spec(path: str | Path | None = None) -> tuple[dict, Path]:
    """The validated spec and the folder its relative paths are resolved against."""
    path = Path(path) if path else default_spec_path()
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"cannot read stimuli spec ({e.strerror})", str(path)) from None
    try:
        spec = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"invalid TOML: {e}", str(path)) from None
    src = str(path)
    check_keys(spec, SPEC_KEYS, src, text)
    if spec.get("format") != SPEC_FORMAT or spec.get("version") != 1:
        raise InputError(f'expected format = "{SPEC_FORMAT}", version = 1', src, "format")
    methods = spec.get("methods")
    if (not isinstance(methods, list) or not methods or len(set(methods)) != len(methods)
            or not all(isinstance(m, str) and m.isidentifier() for m in methods)):
        raise InputError("methods must be a list of distinct method ids", src, "methods")
    solver = spec.setdefault("solver", {})
    if not isinstance(solver, dict):
        raise InputError("solver must be a table", src, "solver")
    for m in methods:
        method_options(spec, m, src)  # every method resolves to a solver and valid options
        expressive_options(spec, m, src)
    phrases = spec.get("phrases")
    if not isinstance(phrases, list) or not phrases:
        raise InputError("expected [[phrases]] with id and text", src, "phrases")
    seen = set()
    for i, ph in enumerate(phrases):
        where = f"phrases[{i}]"
        pid = ph.get("id")
        if not isinstance(pid, str) or not pid.isidentifier():
            raise InputError(f"id must be an identifier, got {pid!r}", src, where)
        if pid in seen:
            raise InputError(f"duplicate phrase id {pid!r}", src, where)
        seen.add(pid)
        if not isinstance(ph.get("text"), str) or not ph["text"].strip():
            raise InputError("text is required (the transcript)", src, where)
        for key in ("audio", "tags"):
            if key in ph and not (path.parent / ph[key]).exists():
                raise InputError(f"{key} file not found: {ph[key]}", src, where)
        if "tags" in ph and "audio" not in ph:
            raise InputError("hand-corrected tags need the recording they time (audio = ...)", src, where)
    spec.setdefault("seed", 0)
    spec["silence"] = {**SILENCE, **spec.get("silence", {})}
    for k, v in spec["silence"].items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= 5:
            raise InputError(f"expected seconds from 0 to 5, got {v!r}", src, f"silence.{k}")
    spec.setdefault("voice", {})
    voice.check(spec["voice"], src)

    check_character(spec, path.parent, src)
    spec.setdefault("render", {})
    if "msaa" in spec["render"]:
        from stimuli.video import check_msaa  # off start-up: 51 ms

        check_msaa(spec["render"]["msaa"], src, "render.msaa")
    return spec, path.parent


class _Builder:
    """One build of a set: what the old manifest says was made from what, what this build has
    made, and the steps of `stimuli.pipeline` per phrase and method, each skipped where its
    file is intact and its key (`step_key`) unchanged."""

    def __init__(self, spec: dict, base: Path, out: Path, force: bool, render: bool,
                 size: str | None, progress):
        self.spec, self.base, self.out, self.force, self.render = spec, base, out, force, render
        self.size = size or spec["render"].get("size", "1280x720")
        self.fps = float(spec["render"].get("fps", 30))
        self.msaa = int(spec["render"].get("msaa", 0))
        self.progress = progress or (lambda done, total, label: None)
        old = out / "manifest.json"
        previous = json.loads(old.read_text()) if old.exists() else {}
        self.old = previous.get("files", {})
        # each phrase's auto limit and the key it was searched from, to skip an unchanged search
        self.old_auto = {(ph["id"], m): f["auto_velocity"] for ph in previous.get("phrases", [])
                         for m, f in ph.get("methods", {}).items() if "auto_velocity" in f}
        self.files: dict[str, dict] = {}
        self.code = code_sha()
        self.built = self.skipped = 0
        self.visemes = default_visemes()
        self.warnings: list[str] = []
        self.done = 0
        phrases, methods = spec["phrases"], spec["methods"]
        self.steps = 1 + len(phrases) * (2 + len(methods) * (3 + (1 if render else 0)))
        self.solvers = {m: method_options(spec, m) for m in methods}
        self.layers = {m: expressive_options(spec, m) for m in methods}
        self.face = self.character = self.avatar_key = self.head = None
        self.char_sha = ""

    def tick(self, label: str) -> None:
        self.done += 1
        self.progress(self.done, self.steps, label)

    def fresh(self, rel: str, key: str) -> bool:
        """True when ``rel`` exists, matches the old manifest, and was made from ``key``."""
        entry = self.old.get(rel)
        path = self.out / rel
        return (not self.force and entry is not None and entry.get("inputs_sha256") == key
                and path.exists() and sha256_file(path) == entry["sha256"])

    def record(self, rel: str, kind: str, key: str) -> str:
        path = self.out / rel
        digest = sha256_file(path)
        self.files[rel] = {"sha256": digest, "bytes": path.stat().st_size, "kind": kind,
                           "inputs_sha256": key, "bit_stable": kind in BIT_STABLE}
        return digest

    def make(self, rel: str, kind: str, key: str, action: Callable[[Path], None]) -> str:
        if self.fresh(rel, key):
            self.skipped += 1
            self.files[rel] = dict(self.old[rel])
            return self.files[rel]["sha256"]
        path = self.out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        action(path)
        self.built += 1
        return self.record(rel, kind, key)

    def sha(self, rel: str) -> str:
        return self.files[rel]["sha256"]

    # --- the set's character ---------------------------------------------------------------

    def make_character(self) -> None:
        """The character every stimulus plays on: our head, or the user's avatar copied as it
        is (each stimulus then gets its weights)."""
        spec, base = self.spec, self.base
        if is_avatar(spec):
            retarget = retarget_of(spec, base)
            src_avatar = base / spec["character"]
            self.avatar_key = step_key("avatar", sha256_file(src_avatar),
                                       sha256_file(base / spec["retarget"]) if "retarget" in spec else None)
            self.char_sha = self.make("character.glb", "character", self.avatar_key,
                                      lambda p: write_atomic(p, src_avatar.read_bytes()))
            self.face = AvatarFace.open(self.out / "character.glb", retarget)
            self.character = manifest_entry(spec, base, self.out / "character.glb", self.face)
        else:
            kind = spec.get("character", LEGACY)
            self.head = build_head(kind)
            self.char_sha = self.make("character.glb", "character", step_key("character", kind, self.code),
                                      lambda p: write_character(p, self.head))
            self.character = head_entry(self.head)
        self.tick("character")

    # --- per phrase: audio and tags ---------------------------------------------------------

    def recorded(self, ph: dict, wav_rel: str, tags_rel: str) -> tuple[str, str]:
        """A phrase with a recording: its audio padded with the set's silences, and its tags
        (hand-corrected, or aligned on the recording as given), moved by the lead-in."""
        lead, tail = self.spec["silence"]["lead_in"], self.spec["silence"]["tail"]
        pid, visemes = ph["id"], self.visemes
        src_audio = self.base / ph["audio"]
        wav_sha = self.make(wav_rel, "wav", step_key("audio", sha256_file(src_audio), lead, tail),
                            lambda p: pad_wav(src_audio, p, lead, tail))
        self.tick(f"{pid}: audio")
        rate = sf.info(str(src_audio)).samplerate
        offset = round(lead * rate) / rate  # whole samples, as pad_wav adds them
        if "tags" in ph:
            src_tags = self.base / ph["tags"]
            key = step_key("hand tags", sha256_file(src_tags), wav_sha)

            def make_tags(p):
                write_tags(p, shifted(read_tags(src_tags, visemes), offset, tail))
        else:
            key = step_key("align", wav_sha, ph["text"], self.code)

            def make_tags(p):
                write_tags(p, shifted(align(src_audio, ph["text"], visemes).tags, offset, tail))
        return wav_sha, self.make(tags_rel, "tags", key, make_tags)

    def spoken(self, ph: dict, speaker: dict, wav_rel: str, tags_rel: str) -> tuple[str, str]:
        """A phrase without a recording: spoken by the set's voice, with the synthesizer's own
        tags, padded and moved by the lead-in; both files from one key."""
        lead, tail = self.spec["silence"]["lead_in"], self.spec["silence"]["tail"]
        out = self.out
        if speaker["fallback_reason"] and not any(w.startswith("voice:") for w in self.warnings):
            self.warnings.append(f"voice: {speaker['fallback_reason']}; phrases spoken by "
                                 f"{speaker['engine']} ({speaker['name']}) instead")
        key = step_key("say", ph["text"], speaker, lead, tail, self.code)
        if self.fresh(wav_rel, key) and self.fresh(tags_rel, key):
            self.files[wav_rel], self.files[tags_rel] = dict(self.old[wav_rel]), dict(self.old[tags_rel])
            self.skipped += 2
        else:
            (out / ph["id"]).mkdir(parents=True, exist_ok=True)
            speak(ph["text"], out / wav_rel, out / tags_rel, speaker["engine"], speaker["name"],
                  speaker["rate"], speaker.get("speed"), speaker.get("pitch"), where="voice")
            offset = pad_wav(out / wav_rel, out / wav_rel, lead, tail)
            write_tags(out / tags_rel, shifted(read_tags(out / tags_rel, self.visemes), offset, tail))
            self.built += 2
            self.record(wav_rel, "wav", key)
            self.record(tags_rel, "tags", key)
        self.tick(f"{ph['id']}: audio")
        return self.sha(wav_rel), self.sha(tags_rel)

    # --- per phrase and method: the clip and its exports ------------------------------------

    def method_files(self, pid: str, m: str, tags, shas: tuple[str, str], frame_size) -> dict:
        """A phrase's clip for method ``m`` and its exports: a glb of our head or the weights
        of the user's avatar, the curves plot and, when rendering, the video."""
        out, visemes = self.out, self.visemes
        wav_sha, tags_sha = shas
        wav_rel = f"{pid}/{pid}.wav"
        clip_rel = f"{pid}/{m}.clip.json"
        (solver, options), layer = self.solvers[m], self.layers[m]
        auto = None
        if auto_velocity(self.spec, m) and solver in WITH_PASS:
            auto = self.auto_limit(pid, m, tags, tags_sha, solver, options)
            chosen = auto["max_velocity"]
            options = replace(options, max_velocity=chosen if chosen is not None else PHYSICAL_MAX_VELOCITY)
        clip_key = step_key("clip", tags_sha, solver, options.to_meta(), visemes.sha256, self.code,
                            layer, wav_sha if layer else None)
        clip_sha = self.make(clip_rel, "clip", clip_key, lambda p: write_clip(
            p, solve(tags, solver, visemes, options, layer, out / wav_rel)))
        self.tick(f"{pid}: {m} clip")
        clip = read_clip(out / clip_rel)
        rates = interval_rates(clip, tags)
        self.warnings += [f"{pid}/{m}: {w}" for w in rate_warnings(rates)]
        if self.face is None:
            glb_rel = f"{pid}/{m}.glb"
            self.make(glb_rel, "glb", step_key("glb", self.char_sha, clip_sha, wav_rel),
                      lambda p: export("glb", clip, p, character=out / "character.glb",
                                       audio_name=Path(wav_rel).name))
            self.tick(f"{pid}: {m} glb")
            files = {"clip": clip_rel, "glb": glb_rel}
        else:
            # Not a copy of the user's avatar per stimulus (`lipsync export --character` makes
            # one): the weights the client plays and the video shows. The avatar's file, its
            # table or convention, and the one driven: a changed choice re-makes the weights
            # though the file is the same.
            weights_rel = f"{pid}/{m}.weights.json"
            self.make(weights_rel, "weights", step_key("weights", self.char_sha, self.avatar_key,
                                                       self.face.kind, clip_sha, FPS, self.code),
                      lambda p: export("weights", clip, p, face=self.face))
            self.tick(f"{pid}: {m} weights")
            files = {"clip": clip_rel, "weights": weights_rel}
        plot_rel = f"{pid}/{m}.curves.png"
        self.make(plot_rel, "plot", step_key("plot", clip_sha, tags_sha, self.code),
                  lambda p: export("plot", clip, p, tags=tags, visemes=visemes))
        self.tick(f"{pid}: {m} plot")
        files |= {"plot": plot_rel, "solver": solver, "options": options.to_meta(), "rates": rates,
                  "expressive": layer}
        if auto:
            files["auto_velocity"] = auto
        if self.render:
            files["video"] = self.video(pid, m, clip, files, wav_sha, clip_sha, frame_size)
        return files

    def auto_limit(self, pid: str, m: str, tags, tags_sha: str, solver: str, options) -> dict:
        """Phrase ``pid``'s own limit for method ``m`` (``max_velocity``: the lowest that keeps
        every requirement; None, with a warning, where none up to the rig's physical maximum
        does), searched again only when what it is searched from changed."""
        key = step_key("auto velocity", tags_sha, solver, options.to_meta(), self.visemes.sha256,
                       self.code, AUTO_STEP, PHYSICAL_MAX_VELOCITY)
        old = self.old_auto.get((pid, m))
        if not self.force and old is not None and old.get("inputs_sha256") == key:
            chosen = old["max_velocity"]
        else:
            chosen = lowest_keeping_limit(tags, solver, self.visemes, options)
        if chosen is None:
            self.warnings.append(f"{pid}/{m}: no velocity limit up to the rig's physical maximum "
                                 f"({PHYSICAL_MAX_VELOCITY:g}/s) keeps every requirement; built at it")
        return {"max_velocity": chosen, "step": AUTO_STEP, "most": PHYSICAL_MAX_VELOCITY,
                "inputs_sha256": key}

    def video(self, pid: str, m: str, clip, files: dict, wav_sha: str, clip_sha: str, frame_size) -> str:
        """The stimulus's mp4: our head playing the clip, or the avatar playing the weights file
        the client plays."""
        out = self.out
        mp4_rel, wav = f"{pid}/{m}.mp4", out / f"{pid}/{pid}.wav"
        context = {"wav": wav, "size": frame_size, "video_fps": self.fps}
        if self.face is None:
            key = step_key("mp4", clip_sha, self.char_sha, wav_sha, self.size, self.fps, self.msaa, self.code)
            context["msaa"] = self.msaa
            context["head"] = self.head
        else:
            weights_sha = self.sha(files["weights"])
            key = step_key("mp4", weights_sha, self.char_sha, wav_sha, self.size, self.fps, self.code)
            context["avatar"] = out / "character.glb"

        def action(p: Path) -> None:
            if self.face is not None:  # the weights the client plays, as the file has them
                context["morphs"] = json.loads((out / files["weights"]).read_text())
            export("mp4", clip, p, **context)

        self.make(mp4_rel, "video", key, action)
        self.tick(f"{pid}: {m} video")
        return mp4_rel

    def manifest(self, speaker: dict | None, entries: list[dict]) -> dict:
        spec = self.spec
        versions = {}
        for name in _PACKAGES:
            try:
                versions[name] = metadata.version(name)
            except metadata.PackageNotFoundError:
                versions[name] = None
        return {
            "format": FORMAT, "version": 1, "seed": spec["seed"], "spec": spec,
            "spec_sha256": inputs_sha256(spec), "visemes_sha256": self.visemes.sha256,
            "code_sha256": self.code, "lipsync_version": __version__,
            "python": platform.python_version(), "packages": versions, "voice": speaker,
            "character": self.character, "methods": spec["methods"], "phrases": entries,
            "render": {"size": self.size, "fps": self.fps, "msaa": self.msaa} if self.render else None,
            "bit_stable": sorted(BIT_STABLE), "files": dict(sorted(self.files.items())),
        }


def build_set(spec_path: str | Path | None, out: str | Path, force: bool = False, render: bool = True,
              size: str | None = None, progress=None) -> dict:
    """Build (or bring up to date) the stimulus set in ``out``; returns the manifest. A build
    that fails leaves nothing it started: a new folder goes, and in an existing set the files
    and folders this run added (what it replaced was already the new build's)."""
    out = Path(out)
    existed = out.exists()
    before = set(out.rglob("*")) if existed else set()
    try:
        return _build_set(spec_path, out, force, render, size, progress)
    except BaseException:
        if not existed:
            shutil.rmtree(out, ignore_errors=True)
        else:
            for p in sorted(set(out.rglob("*")) - before, key=lambda p: len(p.parts), reverse=True):
                with contextlib.suppress(OSError):
                    p.rmdir() if p.is_dir() and not p.is_symlink() else p.unlink()
        raise


def _build_set(spec_path: str | Path | None, out: Path, force: bool, render: bool, size: str | None,
               progress) -> dict:
    spec, base = load_spec(spec_path)
    # The voice is resolved before any work, where a phrase needs one: a voice that cannot speak
    # fails the build with nothing made (a set of recordings needs no engine at all).
    speaker = voice.resolve(spec["voice"], str(spec_path or default_spec_path())) \
        if any("audio" not in ph for ph in spec["phrases"]) else None
    out.mkdir(parents=True, exist_ok=True)
    b = _Builder(spec, base, out, force, render, size, progress)
    frame_size = None
    if render:
        from stimuli.video import parse_size  # off start-up: 56 ms

        frame_size = parse_size(b.size, "render.size")  # checked once, before any work
    b.make_character()
    entries = []
    for ph in spec["phrases"]:
        pid = ph["id"]
        wav_rel, tags_rel = f"{pid}/{pid}.wav", f"{pid}/{pid}.tags.json"
        shas = (b.recorded(ph, wav_rel, tags_rel) if "audio" in ph
                else b.spoken(ph, speaker, wav_rel, tags_rel))
        b.tick(f"{pid}: tags")
        tags = read_tags(out / tags_rel, b.visemes)
        entry = {"id": pid, "text": ph["text"], "practice": bool(ph.get("practice", False)),
                 "audio": wav_rel, "tags": tags_rel, "duration": tags.duration, "methods": {}}
        for m in spec["methods"]:
            entry["methods"][m] = b.method_files(pid, m, tags, shas, frame_size)
        entries.append(entry)
    manifest = b.manifest(speaker, entries)
    write_json(out / "manifest.json", manifest)
    manifest["_built"], manifest["_skipped"], manifest["_warnings"] = b.built, b.skipped, b.warnings
    return manifest


def rate_warnings(rates: dict) -> list[str]:
    """What a clip misses of what its sounds need (``metrics.interval_rates``), in words."""
    out = []
    for key, what, bad_is_hit in (("bilabial_sealed", "P/B/M sealed", False),
                                  ("labiodental_tucked", "F/V lower lip tucked", False),
                                  ("vowel_sealed_midpoint", "vowels sealed at their midpoint", True)):
        r = rates[key]
        misses = r["hits"] if bad_is_hit else r["tags"] - r["hits"]
        if r["tags"] and misses:
            out.append(f"{what} {r['hits']}/{r['tags']}")
    return out


def check_set(folder: str | Path) -> list[str]:
    """Problems with a stimulus set against its manifest (empty when it is intact)."""
    folder = Path(folder)
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except OSError:
        return [f"{path}: no manifest"]
    except json.JSONDecodeError as e:
        return [f"{path}: invalid JSON ({e.msg})"]
    if manifest.get("format") != FORMAT:
        return [f"{path}: not a stimulus manifest"]
    problems = []
    for rel, entry in manifest.get("files", {}).items():
        p = folder / rel
        if not p.exists():
            problems.append(f"{rel}: missing")
        elif sha256_file(p) != entry["sha256"]:
            problems.append(f"{rel}: modified (SHA-256 differs from the manifest)")
    return problems
