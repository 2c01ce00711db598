"""Where each tag's constraints hold: an interval of its sound, not only its onset.

A tag's sound runs from its time to its ``end`` (or to the next tag, or to the end of the audio
for the last one), never into the next tag's; a tag without ``end`` whose next tag is more than
`PAUSE_GAP` later runs into a pause, and its sound ends `OPEN_SOUND` after its onset. Its
viseme's ``span`` (fractions of that sound, in ``visemes.toml``) says which part of it the
constraints cover: a vowel's opening over its nucleus; a stop's (``hold = "release"``) from the
span's start until its release (the tag's ``release``, else the end of its sound). A span of
(0, 0) is the onset instant alone, the paper's reading. Times are seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from lipsync_core.articulation.emotion import emotion_per_tag
from lipsync_core.articulation.tagged import tag_constraints
from lipsync_core.constraints import Constraint
from lipsync_core.tags import MIN_GAP, TagTrack
from lipsync_core.visemes import VisemeSet

#: A gap (s) to the next tag longer than this is a pause (the solver's default pause threshold).
PAUSE_GAP = 0.45
#: How long (s) the sound of a tag without ``end`` lasts when a pause follows it: the pause's
#: rest begins ramping in a ramp's time (0.2 s) after it, so no held constraint meets the rest.
OPEN_SOUND = 0.25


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
    """Tag i's sound (s): its time to its end, cut at the next tag (or the audio's end); without
    an end, to the next tag, or `OPEN_SOUND` when a pause (`PAUSE_GAP`) follows."""
    tag = tags.tags[i]
    nxt = tags.tags[i + 1].time if i + 1 < len(tags.tags) else max(tags.duration, tag.time)
    open_end = tag.time + OPEN_SOUND if nxt - tag.time > PAUSE_GAP else nxt
    end = tag.end if tag.end is not None else open_end
    return tag.time, max(tag.time, min(end, nxt))


def held_interval(tags: TagTrack, i: int, span: tuple[float, float], hold: str = "span"
                  ) -> tuple[float, float]:
    """The part of tag i's sound that ``span`` (fractions) covers, in seconds; with ``hold``
    "release" from the span's start to the tag's release (else its sound's end). It ends at
    least `MIN_GAP` before the next tag, so keys of successive tags never meet; a part shorter
    than `MIN_GAP` is the instant where it starts."""
    s, e = sound_interval(tags, i)
    a = s + span[0] * (e - s)
    release = tags.tags[i].release
    # a release at or before the span's start tells nothing of the closure: the sound's end then
    until_release = min(release, e) if release is not None and release > a else e
    b = until_release if hold == "release" else s + span[1] * (e - s)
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

    def select(self, keep: np.ndarray) -> HeldTable:
        """The rows where ``keep`` (bool, one per row) is true."""
        return HeldTable(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))

    def rows(self) -> list[Held]:
        return [Held(*r) for r in zip(self.param, self.start.tolist(), self.end.tolist(), self.constraint,
                                      self.tag.tolist(), self.viseme, self.required.tolist(), strict=True)]


@lru_cache(maxsize=16)
def _constraint_rows(visemes: VisemeSet) -> tuple[dict[str, int], np.ndarray, np.ndarray,
                                                  np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """Every viseme's constraints as one table (made once per viseme set): the viseme's index,
    its first row and row count, its span, whether it holds until the release, and the columns
    (param, constraint, kind, lo, hi, required) of the rows in each viseme's constraint order."""
    index, first, count, span, release = {}, [], [], [], []
    cols: tuple[list, ...] = ([], [], [], [], [], [])
    for k, (name, vis) in enumerate(visemes.visemes.items()):
        index[name] = k
        first.append(len(cols[0]))
        count.append(len(vis.constraints))
        span.append(vis.span)
        release.append(vis.hold == "release")
        for p, c in vis.constraints.items():
            for col, value in zip(cols, (p, c, c.kind, c.lo, c.hi, p in vis.requires), strict=True):
                col.append(value)
    arrays = tuple(np.array(col, dtype=d) for col, d in
                   zip(cols, (object, object, object, float, float, bool), strict=True))
    return (index, np.array(first, dtype=int), np.array(count, dtype=int),
            np.array(span, dtype=float).reshape(-1, 2), np.array(release, dtype=bool), arrays)


def held_table(tags: TagTrack, visemes: VisemeSet, spans: bool = True,
               expression: bool = False) -> HeldTable:
    """Every tag's constraints with their intervals (`held_interval`, vectorized), in tag order;
    with ``spans`` False each at its tag's instant (the paper's reading). A relative constraint
    is a change made at one instant: it holds at its interval's start. With ``expression`` each
    tag's constraints are those its expression makes of its viseme's
    (`lipsync_core.articulation.tagged`: effort, emotion targets); what the solver aims for, not
    what the checks hold it to."""
    index, first, count, span_of, to_release, (param, cons, kind, lo, hi, req) = _constraint_rows(visemes)
    n = len(tags.tags)
    t = np.array([tag.time for tag in tags.tags], dtype=float)
    names = np.array([tag.viseme for tag in tags.tags], dtype=object)
    vid = np.array([index[tag.viseme] for tag in tags.tags], dtype=int)
    if spans and n:
        nxt = np.append(t[1:], max(tags.duration, t[-1]))
        end = np.array([np.nan if tag.end is None else tag.end for tag in tags.tags], dtype=float)
        open_end = np.where(nxt - t > PAUSE_GAP, t + OPEN_SOUND, nxt)  # no end: `sound_interval`
        e = np.maximum(t, np.minimum(np.where(np.isnan(end), open_end, end), nxt))
        span = span_of[vid]
        rel = np.array([np.nan if tag.release is None else tag.release for tag in tags.tags], dtype=float)
        a = t + span[:, 0] * (e - t)
        until_release = np.where(np.isnan(rel) | (rel <= a), e, np.minimum(rel, e))
        b = np.where(to_release[vid], until_release, t + span[:, 1] * (e - t))
        b[:-1] = np.minimum(b[:-1], t[1:] - MIN_GAP)
        b = np.where(b - a < MIN_GAP, a, b)
    else:
        a = b = t
    if expression:
        return _expressive_table(tags, visemes, a, b, names)
    cnt = count[vid]
    tag = np.repeat(np.arange(n), cnt)
    row = np.repeat(first[vid] - (np.cumsum(cnt) - cnt), cnt) + np.arange(len(tag))
    start = a[tag]
    relative = kind[row] == "relative"
    return HeldTable(param[row], start, np.where(relative, start, b[tag]), cons[row], kind[row],
                     lo[row], hi[row], tag, names[tag], req[row])


def _expressive_table(tags: TagTrack, visemes: VisemeSet, a: np.ndarray, b: np.ndarray,
                      names: np.ndarray) -> HeldTable:
    """`held_table` rows from each tag's expressive constraints, tag by tag."""
    rows: list[tuple] = []
    for i, (tag, emo) in enumerate(zip(tags.tags, emotion_per_tag(tags), strict=True)):
        requires = visemes[tag.viseme].requires
        for p, c in tag_constraints(tag, visemes, emo).items():
            rows.append((p, c, c.kind, c.lo, c.hi, i, p in requires and p in visemes[tag.viseme].constraints))
    if not rows:
        z = np.zeros(0)
        return HeldTable(z.astype(object), z, z, z.astype(object), z.astype(object), z, z,
                         z.astype(int), z.astype(object), z.astype(bool))
    cols = list(zip(*rows, strict=True))
    tag = np.array(cols[5], dtype=int)
    kind = np.array(cols[2], dtype=object)
    cons = np.empty(len(rows), dtype=object)
    cons[:] = cols[1]
    start = a[tag]
    return HeldTable(np.array(cols[0], dtype=object), start,
                     np.where(kind == "relative", start, b[tag]), cons, kind,
                     np.array(cols[3], dtype=float), np.array(cols[4], dtype=float), tag,
                     names[tag], np.array(cols[6], dtype=bool))


def held_constraints(tags: TagTrack, visemes: VisemeSet, spans: bool = True) -> list[Held]:
    """Every tag's constraints with their intervals, in tag order, as `Held` rows (see
    `held_table`)."""
    return held_table(tags, visemes, spans).rows()
