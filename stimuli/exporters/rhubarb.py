"""Rhubarb Lip Sync's mouth cues, as Rhubarb 1.13 writes them (TSV, XML, JSON): one drawn shape
per sound, from each tag's viseme through `stimuli/rhubarb_shapes.toml`. Built on the tags, not
on the curves: every P/B/M gets the closed shape A over its whole sound."""

from __future__ import annotations

import json
from pathlib import Path
from xml.sax.saxutils import escape

from lipsync_core.clip import Clip
from lipsync_core.fileio import write_atomic
from lipsync_core.tags import TagTrack
from stimuli.exporters.base import Exporter, name_for, viseme_table

TABLE = "rhubarb_shapes.toml"

LOSES = ("the tongue, the jaw apart from the lips and every articulator's own timing (one drawn "
         "shape per sound)")


def mouth_cues(tags: TagTrack, extended: bool = True) -> list[tuple[float, float, str]]:
    """(start s, end s, shape) per run of sounds with the same shape, to the audio's end, times
    rounded to Rhubarb's hundredths; a tag whose viseme has no shape is an error naming it."""
    table = viseme_table(TABLE)
    cues: list[tuple[float, float, str]] = []
    for i, tag in enumerate(tags.tags):
        shape = name_for(tag.viseme, table["shapes"], i, TABLE)
        if not extended:
            shape = table["basic"].get(shape, shape)
        start = max(round(tag.time, 2), cues[-1][1] if cues else 0.0)
        end = round(tags.tags[i + 1].time if i + 1 < len(tags.tags) else max(tags.duration, tag.time), 2)
        if shape == "A" and tag.viseme == "PP":
            end = max(end, round(start + 0.01, 2))  # a seal is never lost to the hundredths
        if end <= start and cues:
            continue
        if cues and cues[-1][2] == shape:
            cues[-1] = (cues[-1][0], end, shape)
        else:
            cues.append((start, max(end, start), shape))
    if cues and cues[0][0] > 0:
        cues.insert(0, (0.0, cues[0][0], "X" if extended else "A"))
    return cues


def _cues(ctx: dict) -> list[tuple[float, float, str]]:
    return mouth_cues(ctx["tags"], ctx.get("extended", True))


def _sound(ctx: dict) -> str:
    return str(ctx.get("audio_name") or "")


def tsv(cues: list[tuple[float, float, str]]) -> str:
    """Rhubarb's TSV: each cue's start and shape; a last line where the final cue ends."""
    lines = [f"{s:.2f}\t{shape}" for s, _, shape in cues]
    if cues:
        lines.append(f"{cues[-1][1]:.2f}\t{cues[-1][2]}")
    return "\n".join(lines) + "\n"


def xml(cues: list[tuple[float, float, str]], sound: str, duration: float) -> str:
    rows = "\n".join(f'    <mouthCue start="{s:.2f}" end="{e:.2f}">{shape}</mouthCue>'
                     for s, e, shape in cues)
    return ('<?xml version="1.0" encoding="utf-8"?>\n<rhubarbResult>\n  <metadata>\n'
            f"    <soundFile>{escape(sound)}</soundFile>\n    <duration>{duration:.2f}</duration>\n"
            f"  </metadata>\n  <mouthCues>\n{rows}\n  </mouthCues>\n</rhubarbResult>\n")


def json_text(cues: list[tuple[float, float, str]], sound: str, duration: float) -> str:
    doc = {"metadata": {"soundFile": sound, "duration": round(duration, 2)},
           "mouthCues": [{"start": s, "end": e, "value": shape} for s, e, shape in cues]}
    return json.dumps(doc, indent=2) + "\n"


def _write_tsv(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, tsv(_cues(ctx)))


def _write_xml(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, xml(_cues(ctx), _sound(ctx), ctx["tags"].duration))


def _write_json(clip: Clip, path: Path, ctx: dict) -> None:
    write_atomic(path, json_text(_cues(ctx), _sound(ctx), ctx["tags"].duration))


_OPTIONS = {"extended": "Rhubarb's extended shapes G, H and X (default true)",
            "audio_name": "the recording named in the metadata"}
EXPORTERS = (
    Exporter("rhubarb-tsv", (".rhubarb.tsv", ".tsv"), _write_tsv, "Rhubarb mouth cues, TSV",
             needs=("tags",), loses=LOSES, options=_OPTIONS),
    Exporter("rhubarb-xml", (".rhubarb.xml", ".xml"), _write_xml, "Rhubarb mouth cues, XML",
             needs=("tags",), loses=LOSES, options=_OPTIONS),
    Exporter("rhubarb-json", (".rhubarb.json",), _write_json, "Rhubarb mouth cues, JSON",
             needs=("tags",), loses=LOSES, options=_OPTIONS),
)
