"""The expressive layer: the face around the lips, over any method (a floor above the methods).

`animate_expressive` runs a method on tags whose articulation effort comes from a speaking
style (`style`) and, given the audio, from each syllable's loudness and pitch (`prosody`; JALI's
jaw and lip axes, kept inside every constraint by `lipsync_core.articulation`, below the
methods), then adds the expression channels of rig version 2: nods, brow raises and head motion
from the voice's prosody, blinks and gaze, and the face of the emotions the tags name
(`motion`; `measures` scores them). A neutral style leaves the mouth exactly as the
method makes it; the same seed gives the same clip.
"""

from __future__ import annotations

import math

import numpy as np

from lipsync_core.clip import Clip
from lipsync_core.expressive.prosody import analyse, nuclei
from lipsync_core.expressive.style import get_style, style_names, with_effort

__all__ = ["animate_expressive", "look_at_angles", "style_names"]


def look_at_angles(point: tuple[float, float, float]) -> tuple[float, float]:
    """(yaw, pitch) in degrees of a point (m) seen from between the character's eyes: x to its
    left, y up, z forward (the listener 1 m ahead is (0, 0, 1)); + yaw left, + pitch down."""
    x, y, z = (float(c) for c in point)
    if z <= 0:
        raise ValueError(f"the point to look at must be in front of the character (z > 0), got {point}")
    return math.degrees(math.atan2(x, z)), math.degrees(math.atan2(-y, math.hypot(x, z)))


def animate_expressive(tags, method: str = "constraint", visemes=None, options=None,
                       audio: np.ndarray | None = None, sample_rate: int | None = None,
                       style: str | None = None, seed: int = 0,
                       listener: tuple[float, float] = (0.0, 0.0)) -> Clip:
    """``method``'s clip of ``tags`` with the expressive layer: effort per tag from ``style``
    (and, with ``audio`` at ``sample_rate``, from the voice), then the expression channels.
    ``listener``: gaze target (yaw, pitch degrees; `look_at_angles`). The clip's
    ``meta.expressive`` says what the layer did."""
    from lipsync_core.expressive.motion import expression_curves  # off start-up: 44 ms
    from lipsync_core.methods import animate

    st = get_style(style)
    nuc = None
    if audio is not None:
        if sample_rate is None:
            raise ValueError("audio needs its sample_rate")
        nuc = nuclei(tags, analyse(audio, sample_rate), visemes)
    driven = with_effort(tags, st, nuc)
    clip = animate(driven, method, visemes, options)
    curves, summary = expression_curves(driven, nuc, st, seed, listener)
    clip.curves.update(curves)
    efforts = [t.articulation for t in driven.tags if t.articulation is not None]
    clip.meta["expressive"] = {
        **summary,
        "audio": audio is not None,
        "listener": {"yaw": listener[0], "pitch": listener[1]},
        "nuclei": len(nuc or []),
        "accents": sum(1 for n in nuc or [] if n.accent),
        "effort": ({"jaw": [min(e[0] for e in efforts), max(e[0] for e in efforts)],
                    "lip": [min(e[1] for e in efforts), max(e[1] for e in efforts)]}
                   if efforts else None),
    }
    return clip
