"""A line's own speed limit: the lowest max velocity at which a method's velocity pass still keeps
every requirement of that line (seals, lip-teeth contacts, vowel openings: the visemes'
``requires``). The paper lets the animator set the limit per phrase ("low values will result in
the appearance of mumbling"); one low limit for every phrase tests that setting, not the method.
A stimulus spec asks for this with ``max_velocity = "auto"``. Limits are fractions of full
travel per second.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.constraint_checks import check_constraints
from lipsync_core.methods import animate
from lipsync_core.methods.options import SolverOptions
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet, default_visemes

#: The limits tried, from STEP up to the rig's physical maximum in steps of STEP (travel/s).
STEP = 0.25
#: The methods with a velocity pass (the others ignore a limit).
WITH_PASS = ("constraint",)


def requirements_kept(clip: Clip, tags: TagTrack, visemes: VisemeSet, spans: bool) -> bool:
    """Whether ``clip`` meets every requirement of ``tags`` (over the spans, or at the instants)
    within its limit: the contact mode keeps them all by going over the limit where it must,
    so a span it reports over the limit counts as one not kept."""
    check = check_constraints(clip.curves, tags, visemes, spans=spans)
    over = (clip.meta.get("velocity") or {}).get("exceeded") or []
    return not over and not bool((check.violated & check.required).any())


def lowest_keeping_limit(tags: TagTrack, method: str, visemes: VisemeSet | None = None,
                         options: SolverOptions | None = None,
                         most: float = rig.PHYSICAL_MAX_VELOCITY) -> float | None:
    """The lowest limit (a multiple of `STEP`, up to ``most``) at which ``method`` with
    ``options`` (its velocity mode, spans or instants) keeps every requirement of ``tags``:
    ``inf`` for a method without a velocity pass, None where no limit up to ``most`` does.
    The limits are tried from the lowest up: the paper's pass is not monotone in its limit, so
    the first that keeps everything is the answer, not a bisection's guess."""
    if method not in WITH_PASS:
        return math.inf
    visemes = visemes or default_visemes()
    options = options or SolverOptions()
    for limit in np.arange(STEP, most + STEP / 2, STEP):
        clip = animate(tags, method, visemes, replace(options, max_velocity=float(limit)))
        if requirements_kept(clip, tags, visemes, options.spans):
            return float(limit)
    return None
