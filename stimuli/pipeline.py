"""One line's pipeline, in named steps: audio (a recording, or text spoken) -> tags (hand-made,
aligned, or the synthesizer's own) -> clip (a method, with or without the expressive layer) ->
exports (each a format of the exporters' table, `stimuli.exporters`).

The stimulus build (`stimuli.build`) and `lipsync batch` (`stimuli.batch.line`) run these steps
and nothing else of their own; `step_key` is the one place a step's inputs are hashed (the
build's manifest records each file's key, a batch line its key), so a changed input re-makes
exactly the steps it feeds.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import soundfile as sf

from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from lipsync_core.expressive import animate_expressive
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.speech.align import align_file
from lipsync_core.speech.alignment import Alignment
from lipsync_core.speech.transcript_checks import MIN_CONFIDENCE, mean_confidence
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet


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
