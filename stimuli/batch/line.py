"""One dialogue line's work, as a worker runs it: audio (given or synthesized) -> tags (given,
aligned or synthesized) -> clip -> the exports asked for, metrics and QA flags.

`process` takes a picklable `Job` (the audio and tags travel as bytes, so a Dask worker on
another machine needs no shared paths; only a user character glb is read by path) and returns a
`Result` whose files are bytes for the client to write: a worker never touches the output
folder, so a dead worker leaves nothing half-written. Everything here is deterministic: the
same job gives the same bytes (espeak-ng speaks in a fresh process for that reason).
"""

from __future__ import annotations

import atexit
import json
import resource
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from lipsync_core.errors import InputError
from lipsync_core.methods import SolverOptions
from lipsync_core.metrics import clip_metrics, limit_words
from lipsync_core.speech.transcript_checks import MIN_CONFIDENCE
from lipsync_core.tags import read_tags, write_tags
from lipsync_core.visemes import default_visemes
from stimuli.avatars.export import is_own_head
from stimuli.avatars.reading import read_avatar
from stimuli.exporters import EXPORTERS, export
from stimuli.heads import KINDS, LEGACY, build_head
from stimuli.pipeline import align, alignment_summary, solve, speak

#: A line is flagged when more of its phones than this sit at the aligner's 30 ms minimum.
SQUEEZED_SHARE = 0.15
_CHARACTER: dict[str, Path] = {}  # our heads by kind, each written once per worker process


@dataclass
class Job:
    id: str
    text: str
    audio: bytes | None = None
    audio_suffix: str = ".wav"
    audio_name: str | None = None   # the recording's file name, for messages
    tags: bytes | None = None
    tags_suffix: str = ".json"
    language: str = "en"
    method: str = "constraint"
    velocity: float = 5.0
    velocity_mode: str = "contact"
    exports: tuple[str, ...] = ("clip",)
    fps: float = 60.0
    engine: str = "espeak"
    voice: str | None = None
    size: str = "640x360"
    character: str | None = None
    head: str | None = None         # our head by kind when no character file is given
    plots: str = "all"              # all, flagged (lines with a QA flag) or none
    min_confidence: float = MIN_CONFIDENCE  # the aligner's --min-confidence
    keep_doubtful: bool = False     # keep an alignment the checks doubt, flagged (--force)
    pronunciations: dict[str, str] | None = None  # [batch] dict's, for the aligner
    calibrate: bool = False         # only align, for `lipsync batch --calibrate` (`_calibrate`)


@dataclass
class Result:
    id: str
    status: str                                     # "ok" or "failed"
    reason: str | None = None
    files: dict[str, bytes] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)     # the report's columns
    flags: list[str] = field(default_factory=list)
    seconds: float = 0.0
    peak_rss_mb: float = 0.0


def english(language: str) -> bool:
    """Whether ``language`` names English, the one language recordings align in (pocketsphinx)."""
    return language.lower() in ("en", "en-us", "en-gb", "english")


def _synthesize(job: Job, tmp: Path) -> tuple[Path, Path]:
    wav, tags = tmp / f"{job.id}.wav", tmp / f"{job.id}.tags.json"
    voice = job.voice or ("slt" if job.engine == "festival" else "en-us" if english(job.language)
                          else job.language)
    speak(job.text, wav, tags, job.engine, voice)
    return wav, tags


def _character(job: Job, tmp: Path) -> Path:
    if job.character:
        return Path(job.character)
    kind = job.head or LEGACY
    if kind not in _CHARACTER:
        from stimuli.export import write_character  # off start-up: 21 ms

        folder = tempfile.mkdtemp(prefix="lipsync-batch-character-")
        # 4 MB per worker and batch run, left in the temp folder until the machine is wiped
        # unless the worker removes it when it exits
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        path = Path(folder) / "character.glb"
        write_character(path, build_head(kind))
        _CHARACTER[kind] = path
    return _CHARACTER[kind]


def _video_head(job: Job):
    """Our head a line's video shows: its kind, or the one its character glb was made as (a
    glb `lipsync character` wrote names its head); None for a user's avatar."""
    if job.character:
        if not is_own_head(job.character):
            return None
        doc = read_avatar(job.character).extras or {}
        return build_head(doc.get("head", LEGACY) if doc.get("head") in KINDS else LEGACY)
    return build_head(job.head or LEGACY)


def _line_tags(job: Job, tmp: Path, visemes, out: Path) -> tuple[Path, object, dict]:
    """The pipeline's audio and tags steps for a job: (the recording, its tags, how they were
    made). A synthesized line's recording is one of its outputs."""
    if job.audio is None:
        wav, tags_path = _synthesize(job, tmp)
        (out / wav.name).write_bytes(wav.read_bytes())
        return wav, read_tags(tags_path, visemes), {"source": f"synthesized ({job.engine})"}
    wav = tmp / (job.audio_name or f"input{job.audio_suffix}")
    wav.write_bytes(job.audio)
    if job.tags is not None:
        src = tmp / f"tags{job.tags_suffix}"
        src.write_bytes(job.tags)
        return wav, read_tags(src, visemes), {"source": "hand-corrected tags"}
    if not english(job.language):
        raise InputError(f"recordings align in English only (pocketsphinx en-us); language is "
                         f"{job.language!r}: give hand-corrected tags instead")
    result = align(wav, job.text, visemes, job.pronunciations, job.min_confidence, job.keep_doubtful)
    return wav, result.tags, alignment_summary(result, job.min_confidence)


def _work(job: Job, tmp: Path) -> Result:
    visemes = default_visemes()
    out = tmp / "out"
    out.mkdir()
    wav, tags, alignment = _line_tags(job, tmp, visemes, out)
    write_tags(out / f"{job.id}.tags.json", tags)
    clip = solve(tags, job.method, visemes,
                 SolverOptions(max_velocity=job.velocity, velocity_mode=job.velocity_mode))
    metrics = clip_metrics(clip, tags, visemes)
    metrics["alignment"] = alignment
    # a user's avatar gets the retargeted weights, our head the exact keys (as `lipsync export`);
    # a glb's animation names the recording it plays with (a synthesized line's is beside it)
    avatar = job.character if job.character and not is_own_head(job.character) else None
    context = {"fps": job.fps, "character": _character(job, tmp) if "glb" in job.exports else None,
               "audio_name": job.audio_name or f"{job.id}.wav", "wav": wav, "size": job.size,
               "avatar": avatar, "tags": tags, "visemes": visemes,
               "head": _video_head(job) if "mp4" in job.exports and avatar is None else None}
    for name in job.exports:  # any of the exporters' table a line can make (`manifest.EXPORTS`)
        export(name, clip, out / f"{job.id}{EXPORTERS[name].suffix}", **context)
    summary, flags = _qa(metrics, clip)
    if job.plots == "all" or (job.plots == "flagged" and flags):
        # the plot costs more than the rest of the line (0.35 s against 0.15): [batch] plots
        export("plot", clip, out / f"{job.id}.curves.png", **context, dpi=80)
    (out / f"{job.id}.metrics.json").write_text(json.dumps(metrics, indent=1, sort_keys=True) + "\n",
                                                 encoding="utf-8")
    files = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    return Result(job.id, "ok", None, files, summary, flags)


def _qa(metrics: dict, clip) -> tuple[dict, list[str]]:
    """The report's columns for a line and its QA flags."""
    rates = metrics["contacts"]
    cons = metrics["constraints"]
    req, others = cons["requirements"], cons["others"]
    exceeded = (clip.meta.get("velocity") or {}).get("exceeded", [])
    summary = {"duration": round(metrics["duration"], 3), "keys": metrics["key_count"],
               "requirements": f"{req['met']}/{req['checked']}",
               "constraints": f"{others['met']}/{others['checked']}",
               "velocity_limit": limit_words(cons), "velocity_limited_spans": len(exceeded)}
    flags = []
    for key, label, bad_is_hit in (("bilabial_sealed", "P/B/M sealed", False),
                                   ("labiodental_tucked", "F/V tucked", False),
                                   ("vowel_sealed_midpoint", "vowels sealed", True)):
        r = rates[key]
        summary[key] = f"{r['hits']}/{r['tags']}"
        if "held_half" in r and r["tags"]:
            summary[key.split("_")[0] + "_held"] = (f"{r['median_share']:.2f} "
                                                   f"({r['held_half']['hits']}/{r['tags']} over half)")
        if r["tags"] and (r["hits"] if bad_is_hit else r["tags"] - r["hits"]):
            flags.append(f"{label} {r['hits']}/{r['tags']}")
    if req["checked"] - req["met"]:
        flags.append(f"requirements not met {req['checked'] - req['met']}")
    # Under a speed limit the solver trades constraints that are not requirements by design
    # (the seals and contacts above are); without one, every constraint should hold.
    if others["checked"] - others["met"] and cons["velocity_limit"] is None:
        flags.append(f"constraints violated {others['checked'] - others['met']}")
    if exceeded:
        flags.append(f"velocity-limited spans {len(exceeded)}")
    a = metrics.get("alignment") or {}
    if a.get("oov"):
        flags.append("pronounced by rules: " + " ".join(sorted(a["oov"])))
    if a.get("squeezed_share", 0) > SQUEEZED_SHARE:
        flags.append(f"alignment doubtful: {a['squeezed_share']:.0%} of phones at the 30 ms minimum")
    flags += [f"kept though doubtful: {finding}" for finding in a.get("doubtful", [])]
    if "confidence" in a:
        summary["confidence"] = a["confidence"]
    return summary, flags


def _calibrate(job: Job, tmp: Path) -> Result:
    """A known-good recording's alignment at every setting: its summary holds `passes_up_to` (the
    highest min_confidence it passes) and ``refused_by``, what refuses it whatever the setting."""
    wav = tmp / (job.audio_name or f"input{job.audio_suffix}")
    wav.write_bytes(job.audio)
    result = align(wav, job.text, default_visemes(), job.pronunciations, 0.0, keep_doubtful=True)
    return Result(job.id, "ok", summary={"passes_up_to": round(result.passes_up_to, 4),
                                         "refused_by": list(result.flagged)})


#: align's hint names the command's flag; a batch keeps a doubtful alignment by its column
_KEEP_HINT = ("--force keeps the alignment, flagged", 'doubtful = "keep" keeps the alignment, flagged')


def process(job: Job) -> Result:
    """Run one line; a failure becomes a `Result` with its reason, never an exception."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lipsync-batch-") as tmp:
        try:
            res = (_calibrate if job.calibrate else _work)(job, Path(tmp))
        except InputError as e:
            res = Result(job.id, "failed", (e.message if not e.where else f"{e.where}: {e.message}")
                         .replace(*_KEEP_HINT))
        except Exception as e:  # noqa: BLE001 - one line's crash must not stop the batch
            res = Result(job.id, "failed", f"{type(e).__name__}: {e}")
        if res.reason:
            res.reason = res.reason.replace(f"{tmp}/", "")  # name the file, not the worker's copy
    res.seconds = time.perf_counter() - t0
    res.peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return res
