"""Where each tag's constraints hold: an interval of its sound, not only its onset.

A tag's sound runs from its time to its ``end`` (or to the next tag, or to the end of the audio
for the last one), never into the next tag's. Its viseme's ``span`` (fractions of that sound, in
``visemes.toml``) says which part of it the constraints cover: a bilabial's closure from its
start, a vowel's opening over its nucleus. A span of (0, 0) is the onset instant alone, the
paper's reading. Times are seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

from lipsync_core.constraints import Constraint
from lipsync_core.tags import MIN_GAP, TagTrack
from lipsync_core.visemes import VisemeSet


@dataclass(frozen=True, slots=True)
class Held:
    """One tag's constraint on one parameter and the interval [start, end] (s) it holds over."""

    param: str
    start: float
    end: float
    constraint: Constraint
    tag: int          # index into the track's tags
    viseme: str
    required: bool    # a requirement the contact velocity mode keeps (the viseme's ``requires``)


def sound_interval(tags: TagTrack, i: int) -> tuple[float, float]:
    """Tag i's sound (s): its time to its end, cut at the next tag (or the audio's end)."""
    tag = tags.tags[i]
    nxt = tags.tags[i + 1].time if i + 1 < len(tags.tags) else max(tags.duration, tag.time)
    end = tag.end if tag.end is not None else nxt
    return tag.time, max(tag.time, min(end, nxt))


def held_interval(tags: TagTrack, i: int, span: tuple[float, float]) -> tuple[float, float]:
    """The part of tag i's sound that ``span`` (fractions) covers, in seconds. It ends at least
    `MIN_GAP` before the next tag, so keys of successive tags never meet; a part shorter than
    `MIN_GAP` is the instant where it starts."""
    s, e = sound_interval(tags, i)
    a = s + span[0] * (e - s)
    b = s + span[1] * (e - s)
    if i + 1 < len(tags.tags):
        b = min(b, tags.tags[i + 1].time - MIN_GAP)
    if b - a < MIN_GAP:
        b = a
    return a, b


def held_constraints(tags: TagTrack, visemes: VisemeSet, spans: bool = True) -> list[Held]:
    """Every tag's constraints with their intervals, in tag order; with ``spans`` False each at
    its tag's instant (the paper's reading). A relative constraint is a change made at one
    instant: it holds at its interval's start."""
    out = []
    for i, tag in enumerate(tags.tags):
        v = visemes[tag.viseme]
        a, b = held_interval(tags, i, v.span) if spans else (tag.time, tag.time)
        for param, c in v.constraints.items():
            out.append(Held(param, a, a if c.kind == "relative" else b, c, i, tag.viseme,
                            param in v.requires))
    return out
