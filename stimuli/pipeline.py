"""One line's pipeline, in named steps: audio (a recording, or text spoken) -> tags (hand-made,
aligned, or the synthesizer's own) -> clip (a method, with or without the expressive layer) ->
exports (each a named format written to a file).

The stimulus build (`stimuli.build`), `lipsync batch` (`stimuli.batch.line`) and `lipsync export`
run these steps and nothing else of their own; `step_key` is the one place a step's inputs are
hashed (the build's manifest records each file's key, a batch line its key), so a changed input
re-makes exactly the steps it feeds.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import soundfile as sf

from lipsync_core.clip import Clip, write_clip
from lipsync_core.errors import InputError
from lipsync_core.expressive import animate_expressive
from lipsync_core.fileio import write_atomic, write_json
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.speech.align import align_file
from lipsync_core.speech.alignment import Alignment
from lipsync_core.speech.transcript_checks import MIN_CONFIDENCE, mean_confidence
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet
from stimuli.arkit import livelink_csv
from stimuli.avatars.export import export_to_character
from stimuli.avatars.weights import weights_document

#: The steps, in order.
STEPS = ("audio", "tags", "clip", "exports")


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes (a recording, hand tags, an avatar: inputs of the steps)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def code_sha() -> str:
    """Hash of the kit's own source: a change of code rebuilds what it makes."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent
    for pkg in ("lipsync_core", "stimuli"):
        for p in sorted((root / pkg).rglob("*")):
            if p.suffix in (".py", ".toml", ".mjs") and "__pycache__" not in p.parts:
                h.update(p.relative_to(root).as_posix().encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def inputs_sha256(*parts) -> str:
    """SHA-256 of ``parts`` as JSON (sorted keys; paths and other objects as their str)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def step_key(step: str, *inputs) -> str:
    """The key of what a step (or one export of it) is made from: its name and its inputs (file
    hashes, settings, the code's hash where the code decides the output)."""
    return inputs_sha256(step, *inputs)


# --- audio and tags --------------------------------------------------------------------------

def speak(text: str, wav: Path, tags: Path, engine: str, voice: str, rate: int | None = None,
          speed: int | None = None, pitch: int | None = None, where: str | None = None) -> None:
    """``text`` spoken into ``wav`` with its exact tags in ``tags``: `lipsync say` in a new
    process. espeak-ng carries state from one utterance to the next, and
    `lipsync_core.speech.espeak.synthesize` undoes that only where its process may fork (a
    video encoder's thread forbids it), so a new process keeps every line reproducible to the
    sample (Festival runs as its own process anyway). ``speed`` and ``pitch``: espeak-ng only;
    ``where``: the setting a failure names."""
    cmd = [sys.executable, "-m", "lipsync_core", "say", text, "-o", str(wav), "--tags", str(tags),
           "--engine", engine, "--voice", voice]
    if rate is not None:
        cmd += ["--rate", str(rate)]
    if engine == "espeak" and speed is not None:
        cmd += ["--speed", str(speed), "--pitch", str(pitch)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        last = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit code {r.returncode}"
        raise InputError(f"speech synthesis failed: {last[:300]}", where)


def align(wav: Path, text: str, visemes: VisemeSet, pronunciations: dict[str, str] | None = None,
          min_confidence: float = MIN_CONFIDENCE, keep_doubtful: bool = False) -> Alignment:
    """A recording's tags from its transcript (`lipsync align`'s aligner and checks)."""
    return align_file(wav, text, pronunciations, visemes, min_confidence, keep_doubtful)


def alignment_summary(result: Alignment, min_confidence: float) -> dict:
    """What a batch report says of an alignment: words rescued by rules, the share of phones at
    the aligner's 30 ms minimum, the words' mean confidence, the checks it was kept despite."""
    speech = [p for p in result.phones if p.phoneme != "SIL"]
    squeezed = sum(1 for p in speech if p.end - p.start <= 0.030 + 1e-9) / max(len(speech), 1)
    return {"source": "aligned (pocketsphinx)", "oov": dict(result.oov),
            "squeezed_share": round(squeezed, 4), "words": len(result.words),
            "confidence": round(mean_confidence(result.phones), 4),
            "passes_up_to": round(result.passes_up_to, 4),
            "min_confidence": min_confidence, "doubtful": list(result.flagged)}


# --- clip ------------------------------------------------------------------------------------

def solve(tags: TagTrack, method: str, visemes: VisemeSet, options: SolverOptions,
          expressive: dict | None = None, wav: Path | None = None) -> Clip:
    """``method``'s clip of ``tags``; with ``expressive`` (``{"style", "seed"}``) the expressive
    layer over it, driven by the recording ``wav`` (mixed to mono)."""
    if expressive is None:
        return animate(tags, method, visemes, options)
    audio, sr = sf.read(str(wav), dtype="float64", always_2d=True)
    return animate_expressive(tags, method, visemes, options, audio.mean(axis=1), sr,
                              expressive["style"], expressive["seed"])


# --- exports ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Export:
    """A named output of a clip: its file suffix and the function that writes it
    (``write(clip, path, context)``; ``context`` holds what some formats need beyond the clip)."""

    name: str
    suffix: str
    write: Callable[[Clip, Path, dict], None]
    what: str


def _write_clip(clip: Clip, path: Path, ctx: dict) -> None:
    write_clip(path, clip)


def _write_csv(clip: Clip, path: Path, ctx: dict) -> None:
    write_clip(path, clip, ctx.get("fps", 60.0), weights=True)


def _write_livelink(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, livelink_csv(clip, ctx.get("fps", 60.0)))


def _write_glb(clip: Clip, path: Path, ctx: dict) -> None:
    # our head gets the exact keys, a user's avatar the retargeted weights; ``clips``: several
    # (name, clip) animations in one file, as `lipsync export` writes them
    clips = ctx.get("clips") or [(ctx.get("name", clip.method), clip)]
    summary = export_to_character(clips, ctx["character"], path,
                                  retarget=ctx.get("retarget"), fps=ctx.get("fps", 60.0),
                                  audio=ctx.get("audio_name"))
    ctx["summary"] = summary


def _write_weights(clip: Clip, path: Path, ctx: dict) -> None:
    write_json(path, weights_document(clip, ctx["face"]))


def _write_mp4(clip: Clip, path: Path, ctx: dict) -> None:
    from stimuli.video import parse_size, render_video  # off start-up: 46 ms

    size = parse_size(ctx["size"]) if isinstance(ctx["size"], str) else ctx["size"]
    render_video(clip, ctx["wav"], path, size, ctx.get("video_fps", 30.0), msaa=ctx.get("msaa", 0),
                 avatar=ctx.get("avatar"), retarget=ctx.get("retarget"), morphs=ctx.get("morphs"))


def _write_plot(clip: Clip, path: Path, ctx: dict) -> None:
    from lipsync_core.plot import figure_png, plot_curves  # off start-up: 578 ms (matplotlib)

    write_atomic(path, figure_png(plot_curves([clip], ctx["tags"], ctx["visemes"]), **(
        {"dpi": ctx["dpi"]} if "dpi" in ctx else {})))


EXPORTS = {e.name: e for e in (
    Export("clip", ".clip.json", _write_clip, "the clip (lipsync.clip JSON)"),
    Export("csv", ".csv", _write_csv, "the clip sampled at fps, with blendshape weights"),
    Export("livelink", ".livelink.csv", _write_livelink, "Live Link Face CSV (ARKit's 52 at fps)"),
    Export("glb", ".glb", _write_glb, "the character with the clip as an animation"),
    Export("weights", ".weights.json", _write_weights, "a user's avatar's morph weights at 60 fps"),
    Export("mp4", ".mp4", _write_mp4, "a video of the character saying the line"),
    Export("plot", ".curves.png", _write_plot, "the clip's curves over its tags"),
)}


def export(fmt: str, clip: Clip, path: str | Path, **context) -> dict:
    """Write ``clip`` as export ``fmt`` (one of `EXPORTS`) to ``path``; returns the context,
    with what the export reports (a retargeted glb's ``summary``)."""
    if fmt not in EXPORTS:
        raise InputError(f"unknown export {fmt!r} (expected one of {', '.join(EXPORTS)})", "exports")
    EXPORTS[fmt].write(clip, Path(path), context)
    return context

