"""The traditional method the paper compares against: a full viseme pose keyed at every onset.

Each viseme becomes one pose: absolute -> its value, min/max -> the bound, range -> the midpoint,
relative -> the previous pose's value + d, an unconstrained parameter -> neutral (0). Poses are
keyed at the tag times, with the same neutral start and end keys and the same tangent rule as the
constraint method, and no velocity pass.
"""

from __future__ import annotations

from lipsync_core import rig
from lipsync_core.articulation.emotion import emotion_per_tag
from lipsync_core.articulation.tagged import has_expression, tag_constraints
from lipsync_core.clip import Clip
from lipsync_core.curves import Curve
from lipsync_core.methods.options import SolverOptions, start_end_keys
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet, default_visemes


def poses(tags: TagTrack, visemes: VisemeSet) -> dict[str, list[float]]:
    """The full pose of every tag: parameter -> one value per tag (fractions of full travel).
    Tags with expression (effort, emotion) pose their expressive constraints
    (`lipsync_core.articulation.tagged`)."""
    out: dict[str, list[float]] = {p: [] for p in rig.PARAMETERS}
    expressive = has_expression(tags)
    moods = emotion_per_tag(tags) if expressive else None
    for i, tag in enumerate(tags.tags):
        cons = (tag_constraints(tag, visemes, moods[i]) if expressive
                else visemes[tag.viseme].constraints)
        for p in rig.PARAMETERS:
            c = cons.get(p)
            prev = out[p][-1] if out[p] else 0.0
            lo, hi = rig.value_range(p)
            out[p].append(min(max(c.pose_value(prev), lo), hi) if c else 0.0)
    return out


def solve_baseline(tags: TagTrack, visemes: VisemeSet | None = None,
                   options: SolverOptions | None = None) -> Clip:
    """Animate ``tags`` by interpolating full viseme poses keyed at their onsets."""
    visemes = visemes or default_visemes()
    opts = options or SolverOptions()
    times = tags.times
    start, end = start_end_keys(times[0], times[-1], tags.duration, opts.ramp)
    kt = ([start] if start is not None else []) + times + ([end] if end is not None else [])
    curves = {}
    for p, values in poses(tags, visemes).items():
        kv = ([0.0] if start is not None else []) + values + ([0.0] if end is not None else [])
        curves[p] = Curve.from_keys(kt, kv)
    meta = {"options": {"ramp": opts.ramp}, "visemes_sha256": visemes.sha256}
    return Clip("baseline", float(tags.duration), curves, meta)
