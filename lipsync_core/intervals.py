"""Where each tag's constraints hold: an interval of its sound, not only its onset.

A tag's sound runs from its time to its ``end`` (or to the next tag, or to the end of the audio
for the last one), never into the next tag's. Its viseme's ``span`` (fractions of that sound, in
``visemes.toml``) says which part of it the constraints cover: a bilabial's closure from its
start, a vowel's opening over its nucleus. A span of (0, 0) is the onset instant alone, the
paper's reading. Times are seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


@dataclass(frozen=True)
class HeldTable:
    """`held_constraints` as parallel arrays, one row per (tag, constrained parameter), in tag
    order: what the solver and the checks use (a long line has tens of thousands of rows)."""

    param: np.ndarray       # parameter name (object)
    start: np.ndarray       # s
    end: np.ndarray         # s (= start for an instant and for a relative constraint)
    constraint: np.ndarray  # Constraint (object)
    kind: np.ndarray        # the constraint's kind (object)
    lo: np.ndarray
    hi: np.ndarray
    tag: np.ndarray         # index into the track's tags
    viseme: np.ndarray      # (object)
    required: np.ndarray    # bool

    def __len__(self) -> int:
        return len(self.start)

    def rows(self) -> list[Held]:
        return [Held(*r) for r in zip(self.param, self.start.tolist(), self.end.tolist(), self.constraint,
                                      self.tag.tolist(), self.viseme, self.required.tolist(), strict=True)]


def held_table(tags: TagTrack, visemes: VisemeSet, spans: bool = True) -> HeldTable:
    """Every tag's constraints with their intervals (`held_interval`, vectorized), in tag order;
    with ``spans`` False each at its tag's instant (the paper's reading). A relative constraint
    is a change made at one instant: it holds at its interval's start."""
    n = len(tags.tags)
    t = np.array([tag.time for tag in tags.tags], dtype=float)
    names = [tag.viseme for tag in tags.tags]
    if spans and n:
        nxt = np.append(t[1:], max(tags.duration, t[-1]))
        end = np.array([np.nan if tag.end is None else tag.end for tag in tags.tags], dtype=float)
        e = np.maximum(t, np.minimum(np.where(np.isnan(end), nxt, end), nxt))
        span = np.array([visemes[v].span for v in names], dtype=float).reshape(n, 2)
        a, b = t + span[:, 0] * (e - t), t + span[:, 1] * (e - t)
        b[:-1] = np.minimum(b[:-1], t[1:] - MIN_GAP)
        b = np.where(b - a < MIN_GAP, a, b)
    else:
        a = b = t
    # rows per viseme, all its tags at once, then back into tag order
    names_arr = np.array(names, dtype=object)
    parts = []
    for v, vis in visemes.visemes.items():
        idx = np.flatnonzero(names_arr == v)
        for k, (p, c) in enumerate(vis.constraints.items()):
            parts.append((idx, k, p, c, p in vis.requires))
    tag = np.concatenate([q[0] for q in parts]) if parts else np.zeros(0, dtype=int)
    order = np.lexsort((np.concatenate([np.full(len(q[0]), q[1]) for q in parts]) if parts else tag, tag))

    def column(value, dtype=object):
        return (np.concatenate([np.full(len(q[0]), value(q), dtype=dtype) for q in parts])[order]
                if parts else np.zeros(0, dtype=dtype))

    tag = tag[order]
    cons = column(lambda q: q[3])
    kind = column(lambda q: q[3].kind)
    relative = kind == "relative"
    start = a[tag]
    return HeldTable(column(lambda q: q[2]), start, np.where(relative, start, b[tag]), cons, kind,
                     column(lambda q: q[3].lo, float), column(lambda q: q[3].hi, float), tag,
                     names_arr[tag] if len(tag) else np.zeros(0, dtype=object),
                     column(lambda q: q[4], bool))


def held_constraints(tags: TagTrack, visemes: VisemeSet, spans: bool = True) -> list[Held]:
    """Every tag's constraints with their intervals, in tag order, as `Held` rows (see
    `held_table`)."""
    return held_table(tags, visemes, spans).rows()
