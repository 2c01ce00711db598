"""Importers of other tools' timing files into `lipsync.tags`: Praat TextGrid (Montreal Forced
Aligner's phones tier, ARPAbet or IPA), Rhubarb Lip Sync cues (TSV or JSON), Audacity label
tracks, and our own CSV. Malformed input raises `InputError` naming the line."""

from __future__ import annotations

import json
import re
import tomllib
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lipsync_core.errors import InputError
from lipsync_core.speech.phonemes import ipa_to_arpabet, ipa_visemes
from lipsync_core.tags import MIN_GAP, TagTrack, build_track, parse_tags_csv
from lipsync_core.visemes import VisemeSet, default_visemes, normalize_phoneme

FORMATS = ("textgrid", "rhubarb", "audacity", "csv")
_SILENCE = {"", "sil", "sp", "spn", "<sil>", "sil0", "pau", "#", "<p:>", "noise"}
_ARPABET = re.compile(r"^[A-Za-z]{1,2}[012]?$")


@lru_cache(maxsize=1)
def rhubarb_shapes() -> dict[str, str]:
    """Rhubarb mouth shape -> viseme (``data/rhubarb_visemes.toml``; approximate)."""
    text = resources.files("lipsync_core").joinpath("data/rhubarb_visemes.toml").read_text()
    return tomllib.loads(text)["shapes"]


def label_entry(label: str, visemes: VisemeSet, source: str, where: str) -> dict | None:
    """A tag entry for an interval label: silence, a viseme name, an ARPAbet phoneme or IPA.
    Several IPA phones in one label keep the first (a tag marks one onset)."""
    s = label.strip()
    if s.lower() in _SILENCE:
        return {"viseme": "sil", "phoneme": "SIL"}
    if s in visemes:
        return {"viseme": s}
    # lower-case "y" is IPA's rounded vowel (French "lune", German "über"), upper-case "Y" the
    # ARPAbet glide; every other one- or two-letter ARPAbet label reads the same either way
    if _ARPABET.match(s) and visemes.viseme_for_phoneme(s) and s != "y":
        return {"phoneme": normalize_phoneme(s)}
    try:
        arpa = ipa_to_arpabet(s)  # English IPA (Montreal Forced Aligner's English models) first
    except KeyError:
        arpa = None
    if arpa is None:  # any other language: by place, manner, height and rounding
        try:
            segments = ipa_visemes(s)
        except KeyError as e:
            raise InputError(f"label {s!r}: unknown symbol {e.args[0]!r} (expected ARPAbet, IPA or "
                             "a viseme name)", source, where) from None
        if segments:
            return {"viseme": segments[0][1], "phoneme": s}
        arpa = []
    if not arpa:
        return {"viseme": "sil", "phoneme": "SIL"}
    return {"phoneme": arpa[0]}


def _merge(entries: list[dict]) -> list[dict]:
    """Drop repeats of the previous viseme/silence and entries within 1 ms of the previous."""
    out: list[dict] = []
    for e in entries:
        if out and (e["time"] - out[-1]["time"] < MIN_GAP
                    or (e.get("viseme") == "sil" and out[-1].get("viseme") == "sil")):
            if "end" in e:
                out[-1]["end"] = e["end"]
            continue
        out.append(e)
    return out


# --- Praat TextGrid -------------------------------------------------------------------------

_TOKEN = re.compile(r'"((?:[^"]|"")*)"|([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)|<exists>|<absent>')


def _textgrid_tokens(text: str):
    """Strings and numbers of a TextGrid (long or short text format) with their line numbers."""
    for n, line in enumerate(text.splitlines(), 1):
        # Keys such as `xmin =` carry no data: keep what follows their '='. Header lines such as
        # `item [1]:` or `intervals [3]:` carry none at all.
        body = line.split("=", 1)[1] if "=" in line and not line.lstrip().startswith('"') else line
        if '"' not in body and (re.match(r"^\s*\w+ \[\d*\]:?\s*$", body) or body.strip().endswith(":")):
            continue
        for m in _TOKEN.finditer(body):
            if m.group(1) is not None:
                yield m.group(1).replace('""', '"'), n
            elif m.group(2) is not None:
                yield float(m.group(2)), n


def parse_textgrid(text: str, source: str = "file.TextGrid", tier: str | None = None,
                   visemes: VisemeSet | None = None) -> TagTrack:
    """Tags from the phones tier of a TextGrid (the tier named ``tier``, else one called
    'phones', else the only interval tier). Words come from a 'words' tier when present."""
    visemes = visemes or default_visemes()
    toks = list(_textgrid_tokens(text.lstrip("\ufeff")))

    def take(i: int, kind: type, what: str):
        if i >= len(toks):
            raise InputError(f"file ends where {what} was expected", source,
                             f"line {toks[-1][1] if toks else 1}")
        v, n = toks[i]
        if not isinstance(v, kind):
            raise InputError(f"expected {what}, got {v!r}", source, f"line {n}")
        return v

    if len(toks) < 2 or toks[0][0] != "ooTextFile" or toks[1][0] != "TextGrid":
        raise InputError('not a Praat TextGrid (expected File type = "ooTextFile", Object class = '
                         '"TextGrid")', source, "line 1")
    i = 2
    take(i, float, "xmin")
    xmax = take(i + 1, float, "xmax")
    n_tiers = int(take(i + 2, float, "the number of tiers"))
    i += 3
    tiers: dict[str, list[tuple[float, float, str, int]]] = {}
    for _ in range(n_tiers):
        cls = take(i, str, "a tier class")
        name = take(i + 1, str, "a tier name")
        i += 4  # class, name, xmin, xmax
        count = int(take(i, float, "the number of intervals"))
        i += 1
        items = []
        for _ in range(count):
            if cls == "IntervalTier":
                a, b = take(i, float, "an interval's xmin"), take(i + 1, float, "an interval's xmax")
                label = take(i + 2, str, "an interval's text")
                line = toks[i + 2][1]  # the label's line
                if b < a:
                    raise InputError(f"interval ends ({b}) before it starts ({a})", source, f"line {line}")
                items.append((a, b, label, line))
                i += 3
            else:  # TextTier points: time, mark
                i += 2
        if cls == "IntervalTier":
            tiers[name] = items
    lower = {k.lower(): k for k in tiers}
    if tier is not None:
        if tier not in tiers:
            raise InputError(f"no tier named {tier!r} (tiers: {', '.join(tiers)})", source)
        phones = tiers[tier]
    elif "phones" in lower:
        phones = tiers[lower["phones"]]
    elif len(tiers) == 1:
        phones = next(iter(tiers.values()))
    else:
        raise InputError(f"which tier holds the phones? found {', '.join(tiers)} (use --tier)", source)
    words = tiers.get(lower.get("words", ""), [])

    def word_at(t: float) -> str | None:
        for a, b, label, _ in words:
            if a <= t < b and label.strip():
                return label.strip()
        return None

    entries = []
    for a, b, label, line in phones:
        e = label_entry(label, visemes, source, f"line {line}")
        e.update(time=round(a, 6), end=round(b, 6))
        if e.get("viseme") != "sil" and (w := word_at(a)):
            e["word"] = w
        entries.append(e)
    return _build(entries, xmax, visemes, source)


def _build(entries: list[dict], duration: float, visemes: VisemeSet, source: str) -> TagTrack:
    entries = _merge(entries)
    if not entries:
        raise InputError("no labelled intervals", source)
    return build_track(entries, max(duration, entries[-1]["time"]), visemes, source,
                       lambda i: f"entry {i + 1}")


# --- Rhubarb Lip Sync ------------------------------------------------------------------------

def parse_rhubarb(text: str, source: str = "cues.tsv", visemes: VisemeSet | None = None) -> TagTrack:
    """Rhubarb cues, TSV (``0.00<TAB>X`` per line), XML (``<mouthCue start end>X``) or JSON
    (``mouthCues``), as Rhubarb 1.13 writes them, mapped to visemes through `rhubarb_shapes`
    (approximate; see data/rhubarb_visemes.toml)."""
    visemes = visemes or default_visemes()
    shapes = rhubarb_shapes()
    entries: list[dict] = []
    duration = 0.0
    if text.lstrip().startswith("<"):
        return _build(*_rhubarb_xml(text, source, shapes), visemes, source)
    if text.lstrip().startswith("{"):
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(f"invalid JSON: {e.msg}", source, f"line {e.lineno}") from None
        cues = obj.get("mouthCues") if isinstance(obj, dict) else None
        if not isinstance(cues, list):
            raise InputError("expected a mouthCues list", source, "mouthCues")
        for k, c in enumerate(cues):
            where = f"mouthCues[{k}]"
            if not isinstance(c, dict) or not isinstance(c.get("start"), int | float):
                raise InputError("expected {start, end, value}", source, where)
            value = c.get("value")
            if value not in shapes:
                raise InputError(f"unknown mouth shape {value!r} (expected A-H or X)", source, where)
            entries.append({"time": float(c["start"]), "viseme": shapes[value], "phoneme": None})
            duration = max(duration, float(c.get("end", c["start"])))
    else:
        for n, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            parts = line.split("\t") if "\t" in line else line.split()
            try:
                t = float(parts[0])
            except (ValueError, IndexError):
                raise InputError(f"expected '<seconds><TAB><shape>', got {line.strip()!r}", source,
                                 f"line {n}") from None
            value = parts[1].strip() if len(parts) > 1 else ""
            if value not in shapes:
                raise InputError(f"unknown mouth shape {value!r} (expected A-H or X)", source,
                                 f"line {n}")
            entries.append({"time": t, "viseme": shapes[value]})
            duration = max(duration, t)
    for e in entries:
        e.pop("phoneme", None)
    return _build(entries, duration, visemes, source)


def _rhubarb_xml(text: str, source: str, shapes: dict) -> tuple[list[dict], float]:
    """Rhubarb's XML: (entries, duration) from its ``mouthCues``; errors name the cue."""
    import xml.etree.ElementTree as ET  # off start-up: 3 ms, for XML files only

    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise InputError(f"invalid XML: {e}", source, f"line {e.position[0]}") from None
    cues = root.find("mouthCues")
    if root.tag != "rhubarbResult" or cues is None:
        raise InputError("expected <rhubarbResult> with <mouthCues>", source, "rhubarbResult")
    entries, duration = [], 0.0
    for k, cue in enumerate(cues.findall("mouthCue")):
        where = f"mouthCues[{k}]"
        try:
            start, end = float(cue.get("start", "")), float(cue.get("end", cue.get("start", "")))
        except ValueError:
            raise InputError("expected start and end seconds", source, where) from None
        value = (cue.text or "").strip()
        if value not in shapes:
            raise InputError(f"unknown mouth shape {value!r} (expected A-H or X)", source, where)
        entries.append({"time": start, "viseme": shapes[value]})
        duration = max(duration, end)
    return entries, duration


# --- Audacity labels -------------------------------------------------------------------------

def parse_audacity(text: str, source: str = "labels.txt", visemes: VisemeSet | None = None) -> TagTrack:
    """An Audacity label track export: ``start<TAB>end<TAB>label`` per line (point labels have
    start == end; spectral-selection lines starting with a backslash are skipped)."""
    visemes = visemes or default_visemes()
    entries = []
    duration = 0.0
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("\\"):
            continue
        parts = line.split("\t")
        if len(parts) < 3:
            raise InputError("expected start, end and label separated by tabs", source, f"line {n}")
        try:
            a, b = float(parts[0]), float(parts[1])
        except ValueError:
            raise InputError(f"start/end must be seconds, got {parts[0]!r}, {parts[1]!r}", source,
                             f"line {n}") from None
        e = label_entry(parts[2], visemes, source, f"line {n}")
        e.update(time=a)
        if b > a:
            e["end"] = b
        entries.append(e)
        duration = max(duration, b)
    return _build(entries, duration, visemes, source)


def import_file(path: str | Path, fmt: str, visemes: VisemeSet | None = None,
                tier: str | None = None) -> TagTrack:
    """Read ``path`` in format ``fmt`` (one of `FORMATS`)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except OSError as e:
        raise InputError(f"cannot read file ({e.strerror})", str(path)) from None
    except UnicodeDecodeError:
        try:
            text = Path(path).read_text(encoding="utf-16")  # Praat writes UTF-16 TextGrids too
        except (UnicodeError, OSError):
            raise InputError("not UTF-8 or UTF-16 text", str(path)) from None
    src = str(path)
    if fmt == "textgrid":
        return parse_textgrid(text, src, tier, visemes)
    if fmt == "rhubarb":
        return parse_rhubarb(text, src, visemes)
    if fmt == "audacity":
        return parse_audacity(text, src, visemes)
    if fmt == "csv":
        return parse_tags_csv(text, src, visemes)
    raise InputError(f"unknown format {fmt!r} (expected one of {', '.join(FORMATS)})", "--format")
