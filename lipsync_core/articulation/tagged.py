"""A tag's constraints with its expression applied: the viseme's, narrowed by the tag's
articulation effort, plus the soft mouth targets of the emotion in force where the viseme leaves
a parameter free. Every method reads a tag's constraints through here when tags carry
expression, so `constraint`, `baseline` and `dominance` get the same layer."""

from __future__ import annotations

import numpy as np

from lipsync_core import rig
from lipsync_core.articulation.effort import axis_effort, effective
from lipsync_core.articulation.emotion import emotion_per_tag, mouth_target
from lipsync_core.constraints import Constraint
from lipsync_core.visemes import VisemeSet

#: Half-width of an emotion's soft mouth target (fractions of full travel): the solver keys the
#: target's edge only where the curve strays further.
TARGET_TOLERANCE = 0.05
#: The viseme of silence: at rest the face takes the emotion's own rest (a smile through a
#: pause), so its absolute-rest constraints give way to the emotion's targets.
REST_VISEME = "sil"


def has_expression(tags) -> bool:
    """Whether any tag of a `TagTrack` carries articulation effort or an emotion."""
    return any(t.articulation is not None or t.emotion is not None for t in tags.tags)


def tag_constraints(tag, visemes: VisemeSet, emotion: tuple[str, float]) -> dict[str, Constraint]:
    """``tag``'s constraints, parameter -> `Constraint`, in the viseme's order then the
    emotion's targets: effort from ``tag.articulation``; ``emotion`` (name, intensity) in force
    at the tag (`emotion.emotion_per_tag`)."""
    vis = visemes[tag.viseme]
    out = {p: effective(c, p, axis_effort(tag.articulation, p)) for p, c in vis.constraints.items()}
    name, level = emotion
    for p in rig.PARAMETERS:
        target = mouth_target(name, level, p)
        if target is None:
            continue
        free = p not in out or (tag.viseme == REST_VISEME and out[p].kind == "absolute")
        if free:
            lo, hi = rig.value_range(p)
            out[p] = Constraint("range", max(lo, target - TARGET_TOLERANCE),
                                min(hi, target + TARGET_TOLERANCE))
    return out


def rest_given_way(tags, held) -> np.ndarray:
    """Rows of a plain `held_table` the expression legitimately replaces: a rest tag's
    absolute-rest constraint on a parameter the emotion in force targets (the face rests
    smiling). The checks leave these out; every other viseme constraint still holds."""
    moods = emotion_per_tag(tags)
    out = np.zeros(len(held), dtype=bool)
    for k in np.flatnonzero(held.viseme == REST_VISEME):
        name, level = moods[int(held.tag[k])]
        out[k] = held.kind[k] == "absolute" and mouth_target(name, level, held.param[k]) is not None
    return out
