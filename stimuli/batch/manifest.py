"""The batch manifest: one dialogue line per row (CSV or JSON lines) or a folder of NAME.wav +
NAME.txt pairs, with defaults from a ``[batch]`` TOML beside it.

Columns: ``id`` (letters, digits, ``_ . -``; unique), ``text`` (the transcript, or what to speak
when there is no audio), ``audio`` (a WAV, FLAC or OGG; relative paths from the manifest's
folder), and optional ``tags`` (hand-corrected tags for that audio), ``language`` (``en``;
another language only for synthesized lines, as an espeak-ng voice), ``method``, ``velocity``
(max articulator speed, travel per second; ``inf`` for none), ``character`` (a glb for the glb
export), ``exports`` (any of clip, csv, glb, livelink, mp4, separated by ``;``, ``,`` or
spaces) and, for recordings the aligner checks, ``speaker`` (a name, for ``[speakers.NAME]``
settings and ``lipsync batch --calibrate``), ``min_confidence`` (0-1, the aligner's
``--min-confidence``) and ``doubtful`` (``fail``, or ``keep`` an alignment the checks doubt,
flagged). The defaults file is ``MANIFEST.toml`` or ``batch.toml`` in the manifest's folder: a
``[batch]`` table (a default for each optional column, the run's settings, and ``dict``, a
CMU-format pronunciations file for every aligned line) and ``[speakers.NAME]`` tables
(``min_confidence``).

A manifest that cannot be read as a whole (not CSV or JSON lines, no ``id`` or ``text`` column, a
duplicated id, a bad defaults file) is an `InputError` naming the file, line and column; a row
whose values are wrong becomes a `Line` with ``error`` set, so one bad row fails alone.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from lipsync_core.errors import InputError
from lipsync_core.methods import METHODS
from lipsync_core.speech.transcript_checks import MIN_CONFIDENCE
from lipsync_core.toml_schema import ANY, check_keys
from stimuli.heads import KINDS

#: What a line may ask for: every format of the exporters' table a line's work can make (not a
#: user avatar's weights, which a stimulus set holds, nor the plot, which [batch] plots decides).
EXPORTS = ("clip", "csv", "glb", "livelink", "mp4", "rhubarb-tsv", "rhubarb-xml", "rhubarb-json",
           "moho-dat", "godot3-tres")
COLUMNS = ("id", "text", "audio", "tags", "language", "method", "velocity", "character", "exports",
           "speaker", "min_confidence", "doubtful")
#: The [batch] table's keys: a default for each optional column, and the run's settings.
DEFAULTS = {"method": "constraint", "velocity": 5.0, "velocity_mode": "contact", "exports": "clip",
            "language": "en", "character": None, "fps": 60.0, "engine": "espeak", "voice": None,
            "size": "640x360", "plots": "all", "min_confidence": MIN_CONFIDENCE, "doubtful": "fail",
            "dict": None}
#: What a speaker's table may set (its lines' column values still win).
SPEAKER_KEYS = ("min_confidence",)
BATCH_KEYS = {"batch": dict.fromkeys(DEFAULTS), "speakers": {ANY: dict.fromkeys(SPEAKER_KEYS)}}
DOUBTFUL = ("fail", "keep")
_ID = re.compile(r"[A-Za-z0-9_.-]{1,100}")


@dataclass
class Line:
    """One dialogue line, its options resolved (paths absolute), or the reason it is invalid."""

    id: str
    row: int                      # line number in the manifest (1: the header of a CSV)
    text: str = ""
    audio: Path | None = None
    tags: Path | None = None
    language: str = "en"
    method: str = "constraint"
    velocity: float = 5.0
    character: Path | None = None
    head: str | None = None       # one of our heads by kind (character = human | cartoon)
    exports: tuple[str, ...] = ("clip",)
    speaker: str | None = None
    min_confidence: float = MIN_CONFIDENCE
    doubtful: str = "fail"        # or "keep": an alignment the checks doubt is kept, flagged
    error: str | None = None      # "line N column C: what was wrong"


def _defaults(manifest: Path) -> dict:
    for candidate in (manifest.with_suffix(".toml"), manifest.parent / "batch.toml",
                      manifest / "batch.toml"):
        if candidate.is_file() and candidate != manifest:
            text = candidate.read_text(encoding="utf-8")
            try:
                raw = tomllib.loads(text)
            except tomllib.TOMLDecodeError as e:
                raise InputError(f"invalid TOML: {e}", str(candidate)) from None
            check_keys(raw, BATCH_KEYS, str(candidate), text)
            d = {**DEFAULTS, **raw.get("batch", {})}
            for key, allowed in (("plots", ("all", "flagged", "none")), ("engine", ("espeak", "festival")),
                                 ("velocity_mode", ("contact", "paper", "strict"))):
                if d[key] not in allowed:
                    raise InputError(f"expected one of {', '.join(allowed)}, got {d[key]!r}", str(candidate),
                                     f"batch.{key}")
            fps = d["fps"]
            if isinstance(fps, bool) or not isinstance(fps, int | float) or not 1 <= fps <= 1000:
                raise InputError(f"expected frames per second from 1 to 1000, got {fps!r}", str(candidate),
                                 "batch.fps")
            if d["doubtful"] not in DOUBTFUL:
                raise InputError(f"expected one of {', '.join(DOUBTFUL)}, got {d['doubtful']!r}",
                                 str(candidate), "batch.doubtful")
            for where, value in [("batch.min_confidence", d["min_confidence"])] + [
                    (f"speakers.{name}.min_confidence", t["min_confidence"])
                    for name, t in raw.get("speakers", {}).items() if "min_confidence" in t]:
                if _confidence(value) is None:
                    raise InputError(f"expected a number from 0 to 1, got {value!r}", str(candidate), where)
            d["speakers"] = raw.get("speakers", {})
            d["pronunciations"] = _pronunciations(d["dict"], candidate)
            return d
    return {**DEFAULTS, "speakers": {}, "pronunciations": None}


def _confidence(value) -> float | None:
    """A ``--min-confidence`` from a TOML value or a cell, or None when it is not one (0-1)."""
    if isinstance(value, bool):
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if 0.0 <= v <= 1.0 else None


def _pronunciations(value, defaults: Path) -> dict[str, str] | None:
    """``[batch] dict``'s pronunciations (a CMU-format file, relative to the defaults file)."""
    if value is None:
        return None
    from lipsync_core.speech.align import parse_dictionary  # off start-up: 20 ms

    if not isinstance(value, str) or not value.strip():
        raise InputError(f"expected the path of a pronunciations file, got {value!r}", str(defaults),
                         "batch.dict")
    path = Path(value) if Path(value).is_absolute() else defaults.parent / value
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"cannot read the pronunciations file {value} ({e.strerror})", str(defaults),
                         "batch.dict") from None
    except UnicodeDecodeError:
        raise InputError(f"the pronunciations file {value} is not UTF-8 text", str(defaults),
                         "batch.dict") from None
    return parse_dictionary(text, str(path))


def _rows(manifest: Path) -> list[tuple[int, dict]]:
    """(line number, raw row) pairs of a CSV, a JSON-lines file or a folder of pairs."""
    if manifest.is_dir():
        rows = []
        for wav in sorted(manifest.glob("*.wav")):
            txt = wav.with_suffix(".txt")
            row = {"id": wav.stem, "audio": wav.name}
            row["text"] = txt.read_text(encoding="utf-8").strip() if txt.exists() else ""
            rows.append((len(rows) + 1, row))
        if not rows:
            raise InputError("no NAME.wav files in this folder (expected NAME.wav + NAME.txt pairs)",
                             str(manifest))
        return rows
    try:
        text = manifest.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"cannot read the manifest ({e.strerror})", str(manifest)) from None
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text (expected a CSV or JSON-lines manifest)", str(manifest)) from None
    if manifest.suffix.lower() in (".jsonl", ".ndjson", ".json"):
        rows = []
        for n, raw in enumerate(text.splitlines(), 1):
            if not raw.strip():
                continue
            try:
                obj = json.loads(raw)
            except json.JSONDecodeError as e:
                raise InputError(f"invalid JSON ({e.msg}, column {e.colno})", str(manifest),
                                 f"line {n}") from None
            if not isinstance(obj, dict):
                raise InputError("expected a JSON object per line", str(manifest), f"line {n}")
            rows.append((n, {k: "" if v is None else v for k, v in obj.items()}))
        return rows
    reader = csv.DictReader(io.StringIO(text))
    if not reader.fieldnames:
        raise InputError("empty manifest (expected a header row: id,text,audio,...)", str(manifest), "line 1")
    header = [h.strip() for h in reader.fieldnames]
    unknown = [h for h in header if h not in COLUMNS]
    if unknown:
        raise InputError(f"unknown column {unknown[0]!r} (expected {', '.join(COLUMNS)})", str(manifest),
                         f"line 1 column {header.index(unknown[0]) + 1}")
    rows = []
    for row in reader:
        n = reader.line_num
        if None in row:  # more cells than the header has
            raise InputError(f"{len(header) + len(row[None])} cells, the header has {len(header)}",
                             str(manifest), f"line {n}")
        rows.append((n, {k.strip(): (v or "").strip() for k, v in row.items()}))
    return rows


def _check_line(n: int, row: dict, base: Path, d: dict) -> Line:
    line = Line(id=str(row.get("id", "")), row=n)

    def bad(column: str, what: str) -> Line:
        line.error = f"line {n} column {column}: {what}"
        return line

    line.text = str(row.get("text", "")).strip()
    if not line.text:
        return bad("text", "a transcript (or the text to speak) is required")
    for key in ("audio", "tags", "character"):
        value = str(row.get(key) or "").strip() or (str(d["character"] or "") if key == "character" else "")
        if key == "character" and value in KINDS:
            line.head = value
            continue
        if value:
            path = Path(value) if Path(value).is_absolute() else base / value
            if not path.is_file():
                also = f" (or one of our heads: {', '.join(KINDS)})" if key == "character" else ""
                return bad(key, f"file not found: {value}{also}")
            setattr(line, key, path)
    if line.tags is not None and line.audio is None:
        return bad("tags", "hand-corrected tags need the recording they time (an audio column)")
    line.language = str(row.get("language") or d["language"]).strip()
    line.method = str(row.get("method") or d["method"]).strip()
    if line.method not in METHODS:
        return bad("method", f"expected one of {', '.join(METHODS)}, got {line.method!r}")
    velocity = row.get("velocity", "")
    velocity = d["velocity"] if velocity in ("", None) else velocity
    try:
        line.velocity = float(velocity)
        if math.isnan(line.velocity) or line.velocity <= 0:
            raise ValueError
    except (TypeError, ValueError):
        return bad("velocity", f"expected a positive number (travel per second) or inf, got {velocity!r}")
    exports = row.get("exports") or d["exports"]
    names = exports if isinstance(exports, list) else re.split(r"[;,\s]+", str(exports).strip())
    names = [e for e in names if e]
    wrong = [e for e in names if e not in EXPORTS]
    if wrong or not names:
        return bad("exports", f"expected some of {', '.join(EXPORTS)}, got {exports!r}")
    line.exports = tuple(e for e in EXPORTS if e in names)
    line.speaker = str(row.get("speaker") or "").strip() or None
    speaker = d["speakers"].get(line.speaker, {}) if line.speaker else {}
    cell = row.get("min_confidence", "")
    value = speaker.get("min_confidence", d["min_confidence"]) if cell in ("", None) else cell
    if _confidence(value) is None:
        return bad("min_confidence", f"expected a number from 0 to 1, got {value!r}")
    line.min_confidence = _confidence(value)
    line.doubtful = str(row.get("doubtful") or d["doubtful"]).strip()
    if line.doubtful not in DOUBTFUL:
        return bad("doubtful", f"expected one of {', '.join(DOUBTFUL)}, got {line.doubtful!r}")
    return line


def read_manifest(path: str | Path) -> tuple[list[Line], dict, Path]:
    """The manifest's lines (invalid rows carry ``error``), the run's defaults, and the folder
    its relative paths are resolved against. Raises `InputError` when the manifest as a whole
    cannot be used."""
    manifest = Path(path)
    if not manifest.exists():
        raise InputError("manifest not found", str(manifest))
    defaults = _defaults(manifest)
    base = manifest if manifest.is_dir() else manifest.parent
    rows = _rows(manifest)
    if not rows:
        raise InputError("no lines in the manifest", str(manifest))
    columns = set().union(*(r.keys() for _, r in rows))
    for required in ("id", "text"):
        if required not in columns:
            raise InputError(f"no {required!r} column (every line needs an id and a text)", str(manifest),
                             "line 1")
    seen: dict[str, int] = {}
    lines = []
    for n, row in rows:
        lid = str(row.get("id", "")).strip()
        if not _ID.fullmatch(lid):
            raise InputError(f"id must be 1-100 letters, digits, _ . or -, got {lid!r}", str(manifest),
                             f"line {n} column id")
        if lid in seen:
            raise InputError(f"duplicate id {lid!r} (first on line {seen[lid]})", str(manifest),
                             f"line {n} column id")
        seen[lid] = n
        row["id"] = lid
        lines.append(_check_line(n, row, base, defaults))
    return lines, defaults, base
