"""The ``lipsync.tags`` format: timed viseme tags (JSON, or CSV ``time,viseme[,phoneme,word,end]``).

Times are seconds from the start of the audio. A tag marks the onset of a viseme: the moment its
constraints must hold.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

from lipsync_core.articulation.emotion import emotion_names
from lipsync_core.errors import InputError
from lipsync_core.fileio import check_header, read_json, write_atomic, write_json
from lipsync_core.visemes import VisemeSet, default_visemes

FORMAT = "lipsync.tags"
VERSION = 1

#: Tags closer than this (s) count as duplicates: nothing visible happens in a millisecond, and
#: keys that close would make near-infinite slopes.
MIN_GAP = 1e-3


@dataclass(frozen=True, slots=True)
class Tag:
    """A viseme onset at ``time`` seconds; ``phoneme``, ``word``, ``end`` (s) and ``confidence``
    (0-1: how well the audio fits the aligned word, from `lipsync align`) are optional.

    Expression (optional, see `lipsync_core.expressive`): ``articulation`` is the effort of the
    jaw and the lips, (jaw, lip) each in [-1, 1] (0 neutral, -1 the least travel the constraints
    allow, +1 the most the expressive layer reaches for); ``emotion`` names an emotion of
    ``data/emotions.toml`` that holds from this tag until a tag names another, at ``intensity``
    (0-1, default 1).

    ``release`` (s, optional): where a stop's closure opens (its burst), found in the audio by
    the aligner or known to the synthesizer; a viseme with ``hold = "release"`` holds its
    constraints until then (else until the end of its sound)."""

    time: float
    viseme: str
    phoneme: str | None = None
    word: str | None = None
    end: float | None = None
    confidence: float | None = None
    articulation: tuple[float, float] | None = None
    emotion: str | None = None
    intensity: float | None = None
    release: float | None = None


@dataclass(frozen=True)
class TagTrack:
    """Tags sorted by strictly increasing time, and the duration of the audio (s)."""

    duration: float
    tags: tuple[Tag, ...]

    @property
    def times(self) -> list[float]:
        return [t.time for t in self.tags]

    def to_json(self) -> dict:
        out = []
        for t in self.tags:
            d = {"time": t.time, "viseme": t.viseme}
            for k in ("phoneme", "word", "end", "release", "confidence", "emotion", "intensity"):
                if getattr(t, k) is not None:
                    d[k] = getattr(t, k)
            if t.articulation is not None:
                d["articulation"] = {"jaw": t.articulation[0], "lip": t.articulation[1]}
            out.append(d)
        return {"format": FORMAT, "version": VERSION, "duration": self.duration, "tags": out}


def shifted(track: TagTrack, offset: float, tail: float = 0.0) -> TagTrack:
    """The track ``offset`` seconds later (the audio gained that much lead-in) and ``tail``
    seconds longer (silence after): every time and end moves, nothing else changes."""
    import dataclasses

    tags = tuple(dataclasses.replace(t, time=t.time + offset,
                                     end=None if t.end is None else t.end + offset,
                                     release=None if t.release is None else t.release + offset)
                 for t in track.tags)
    return TagTrack(track.duration + offset + tail, tags)


def _number(x: object, source: str, where: str, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise InputError(f"{what} must be a finite number of seconds, got {x!r}", source, where)
    return float(x)


def _expression(e: dict, source: str, where: str
                ) -> tuple[tuple[float, float] | None, str | None, float | None]:
    """A tag entry's optional ``articulation`` {jaw, lip}, ``emotion`` and ``intensity``."""
    art = e.get("articulation")
    if art is not None:
        if not isinstance(art, dict) or set(art) - {"jaw", "lip"}:
            raise InputError(f"articulation must be an object with jaw and/or lip, got {art!r}",
                             source, f"{where}.articulation")
        vals = []
        for k in ("jaw", "lip"):
            v = art.get(k, 0.0)
            if isinstance(v, bool) or not isinstance(v, int | float) or not -1.0 <= v <= 1.0:
                raise InputError(f"{k} must be a number from -1 to 1, got {v!r}", source,
                                 f"{where}.articulation.{k}")
            vals.append(float(v))
        art = (vals[0], vals[1])
    emotion = e.get("emotion")
    if emotion is not None and (not isinstance(emotion, str) or emotion not in emotion_names()):
        raise InputError(f"unknown emotion {emotion!r} (expected one of "
                         f"{', '.join(emotion_names())})", source, f"{where}.emotion")
    intensity = e.get("intensity")
    if intensity is not None:
        if (isinstance(intensity, bool) or not isinstance(intensity, int | float)
                or not 0.0 <= intensity <= 1.0):
            raise InputError(f"intensity must be a number from 0 to 1, got {intensity!r}", source,
                             f"{where}.intensity")
        intensity = float(intensity)
    return art, emotion, intensity


def build_track(entries: list[dict], duration: float | None, visemes: VisemeSet | None = None,
                source: str = "tags", label=lambda i: f"tags[{i}]") -> TagTrack:
    """Validate raw tag entries (dicts with time, viseme|phoneme, ...) into a `TagTrack`.

    Every entry must have a known viseme (or a phoneme the viseme set maps), a finite time >= 0,
    at least `MIN_GAP` after the previous entry, and not past ``duration``. ``label(i)`` names entry i in
    errors (a JSON path or a CSV line). ``duration`` None means the last tag's end or time.
    """
    visemes = visemes or default_visemes()
    tags: list[Tag] = []
    for i, e in enumerate(entries):
        where = label(i)
        if not isinstance(e, dict):
            raise InputError("expected an object with time and viseme (or phoneme)", source, where)
        if "time" not in e:
            raise InputError("missing time", source, where)
        t = _number(e["time"], source, where, "time")
        if t < 0:
            raise InputError(f"time {t} is negative", source, where)
        if tags and t < tags[-1].time:
            raise InputError(f"time {t} is before {label(i - 1)} at {tags[-1].time} "
                             "(tags must be sorted by time)", source, where)
        if tags and t - tags[-1].time < MIN_GAP:
            raise InputError(f"duplicate time {t}: {label(i - 1)} is at {tags[-1].time} "
                             f"(tags must be at least {MIN_GAP * 1000:g} ms apart)", source, where)
        if tags and tags[-1].release is not None and tags[-1].release > t:
            raise InputError(f"{label(i - 1)}'s release {tags[-1].release} is after this tag at {t}",
                             source, label(i - 1))
        phoneme = e.get("phoneme") or None
        viseme = e.get("viseme") or None
        if phoneme is not None and not isinstance(phoneme, str):
            raise InputError(f"phoneme must be a string, got {phoneme!r}", source, where)
        if viseme is not None and not isinstance(viseme, str):
            raise InputError(f"viseme must be a string, got {viseme!r}", source, where)
        if viseme is None:
            if phoneme is None:
                raise InputError("needs a viseme or a phoneme", source, where)
            viseme = visemes.viseme_for_phoneme(phoneme)
            if viseme is None:
                raise InputError(f"unknown phoneme {phoneme!r} (not in the viseme set's phoneme table)",
                                 source, where)
        elif viseme not in visemes:
            raise InputError(f"unknown viseme {viseme!r} (expected one of {', '.join(visemes.visemes)})",
                             source, where)
        word = e.get("word") or None
        if word is not None and not isinstance(word, str):
            raise InputError(f"word must be a string, got {word!r}", source, where)
        end = e.get("end")
        if end is not None:
            end = _number(end, source, where, "end")
            if end < t:
                raise InputError(f"end {end} is before time {t}", source, where)
        release = e.get("release")
        if release is not None:
            release = _number(release, source, where, "release")
            if not t <= release <= (end if end is not None else math.inf):
                raise InputError(f"release {release} is outside the tag's sound ({t} to "
                                 f"{'its end ' + str(end) if end is not None else 'the next tag'})",
                                 source, where)
        confidence = e.get("confidence")
        if confidence is not None:
            if (isinstance(confidence, bool) or not isinstance(confidence, int | float)
                    or not 0.0 <= confidence <= 1.0):
                raise InputError(f"confidence must be a number from 0 to 1, got {confidence!r}",
                                 source, where)
            confidence = float(confidence)
        tags.append(Tag(t, viseme, phoneme, word, end, confidence,
                        *_expression(e, source, where), release=release))
    if not tags:
        raise InputError("no tags", source, "tags")
    last = max(tags[-1].time, tags[-1].end or 0.0)
    if duration is None:
        duration = last
    elif duration < tags[-1].time:
        raise InputError(f"duration {duration} is before the last tag at {tags[-1].time}", source,
                         "duration")
    return TagTrack(duration, tuple(tags))


def parse_tags_json(obj: object, source: str = "tags.json", visemes: VisemeSet | None = None
                    ) -> TagTrack:
    """Validate a decoded ``lipsync.tags`` JSON document."""
    check_header(obj, FORMAT, (VERSION,), source)
    duration = _number(obj.get("duration"), source, "duration", "duration")
    if duration < 0:
        raise InputError("duration must not be negative", source, "duration")
    entries = obj.get("tags")
    if not isinstance(entries, list):
        raise InputError("expected a list of tags", source, "tags")
    return build_track(entries, duration, visemes, source)


def parse_tags_csv(text: str, source: str = "tags.csv", visemes: VisemeSet | None = None
                   ) -> TagTrack:
    """Parse the CSV form: ``time,viseme`` rows, optionally ``phoneme,word,end,confidence`` columns, an
    optional header row. The duration is the last tag's end (or time)."""
    rows = list(csv.reader(io.StringIO(text)))
    columns = ["time", "viseme", "phoneme", "word", "end", "confidence"]
    first = 0
    lines = [i + 1 for i in range(len(rows))]
    if rows and rows[0] and rows[0][0].strip().lower() == "time":
        columns = [c.strip().lower() for c in rows[0]]
        if "viseme" not in columns and "phoneme" not in columns:
            raise InputError("header needs a viseme or phoneme column", source, "line 1")
        first = 1
    entries, entry_lines = [], []
    for row, line in zip(rows[first:], lines[first:], strict=True):
        if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        if len(row) > len(columns):
            raise InputError(f"{len(row)} fields, expected at most {len(columns)} "
                             f"({','.join(columns)})", source, f"line {line}")
        e: dict = {}
        for col, cell in zip(columns, row, strict=False):
            cell = cell.strip()
            if col in ("time", "end", "confidence") and cell:
                try:
                    e[col] = float(cell)
                except ValueError:
                    raise InputError(f"{col} {cell!r} is not a number", source, f"line {line}") from None
            elif cell:
                e[col] = cell
        entries.append(e)
        entry_lines.append(line)
    return build_track(entries, None, visemes, source, lambda i: f"line {entry_lines[i]}")


def read_tags(path: str | Path, visemes: VisemeSet | None = None) -> TagTrack:
    """Read a tags file: ``.csv`` is the CSV form, anything else ``lipsync.tags`` JSON."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise InputError(f"cannot read file ({e.strerror})", str(path)) from None
        return parse_tags_csv(text, str(path), visemes)
    return parse_tags_json(read_json(path), str(path), visemes)


def write_tags(path: str | Path, track: TagTrack) -> None:
    """Write ``track`` as ``lipsync.tags`` JSON (or CSV for a ``.csv`` path), atomically."""
    path = Path(path)
    if path.suffix.lower() != ".csv":
        write_json(path, track.to_json())
        return
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    scored = any(t.confidence is not None for t in track.tags)  # the column only when it says something
    w.writerow(["time", "viseme", "phoneme", "word", "end"] + (["confidence"] if scored else []))
    for t in track.tags:
        w.writerow([repr(t.time), t.viseme, t.phoneme or "", t.word or "",
                    "" if t.end is None else repr(t.end)]
                   + (["" if t.confidence is None else repr(t.confidence)] if scored else []))
    write_atomic(path, buf.getvalue())

