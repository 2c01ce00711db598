"""Objective measures of a clip against its tags: how methods compare without a study.

Velocities are in fractions of full travel per second, accelerations per s^2, jerk per s^3;
every figure is computed exactly from the Hermite segments (no sampling).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.constraint_checks import check_constraints
from lipsync_core.curves import (
    Curve,
    segment_jerk,
    segment_peak_accel,
    segment_peak_speed,
)
from lipsync_core.intervals import sound_interval
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet, default_visemes, normalize_phoneme, phoneme_classes

#: Largest |in_tangent - out_tangent| (per second) still counted as C1 continuous.
C1_TOLERANCE = 1e-9


def _visemes_of(visemes: VisemeSet, phonemes: str) -> set[str]:
    return {v for p in phonemes.split() if (v := visemes.viseme_for_phoneme(p))}


def _rate(hits: np.ndarray) -> dict:
    n = int(hits.size)
    k = int(hits.sum())
    return {"tags": n, "hits": k, "rate": (k / n) if n else None}


def contact_rates(clip: Clip, tags: TagTrack, visemes: VisemeSet) -> dict:
    """Bilabial closure (lips sealed at the onset of each P/B/M viseme tag) and labiodental
    contact (lower lip tucked, lips close, at each F/V viseme tag); thresholds in rig.toml."""
    bilabial = _visemes_of(visemes, "P B M")
    labiodental = _visemes_of(visemes, "F V")
    times = np.array(tags.times)
    names = np.array([t.viseme for t in tags.tags], dtype=object)
    values = clip.evaluate(times)
    aperture = rig.measure("lip_aperture", values)
    c = rig.CONTACTS
    sealed = aperture <= c["seal_max_aperture"]
    tucked = ((values["lower_lip_in"] >= c["labiodental_min_lower_lip_in"])
              & (aperture <= c["labiodental_max_aperture"]))
    is_b = np.isin(names, list(bilabial))
    is_f = np.isin(names, list(labiodental))
    return {"bilabial_closure": _rate(sealed[is_b]), "labiodental_contact": _rate(tucked[is_f])}


#: Sampling step (s) of the interval rates: a sound is 30 ms or more, a step of 1 ms finds the
#: instant of a seal or a contact to within a millisecond.
INTERVAL_STEP = 1e-3


def interval_rates(clip: Clip | Callable[[np.ndarray], Mapping[str, np.ndarray]], tags: TagTrack
                   ) -> dict:
    """Per phonetic class (``data/phoneme_classes.toml``), over each tagged phoneme's sound
    (its time to its end, or to the next tag):

    - ``bilabial_sealed``: P/B/M whose lips seal at some instant of the sound;
    - ``labiodental_tucked``: F/V whose lower lip is tucked, lips close, at some instant;
    - ``vowel_sealed_midpoint``: vowels whose lips are sealed at the sound's midpoint (lower is
      better); ``vowel_open_nucleus``: vowels open over the whole middle half.

    ``clip`` may also be any function of times (s) -> parameter -> values, to score animation
    made elsewhere on the same rig. Tags without a phoneme are left out. The sound is sampled
    every `INTERVAL_STEP`."""
    evaluate = clip.evaluate if isinstance(clip, Clip) else clip
    classes = phoneme_classes()
    c = rig.CONTACTS
    groups: dict[str, list[tuple[float, float]]] = {"bilabial": [], "labiodental": [], "vowel": []}
    for i, tag in enumerate(tags.tags):
        ph = normalize_phoneme(tag.phoneme) if tag.phoneme else None
        for name, members in groups.items():
            if ph in classes[name]:
                members.append(sound_interval(tags, i))

    def aperture_and_tuck(s: float, e: float):
        x = np.arange(s, max(e, s) + 1e-12, INTERVAL_STEP)
        v = evaluate(x)
        ap = rig.measure("lip_aperture", v)
        tuck = v["lower_lip_in"] >= c["labiodental_min_lower_lip_in"]
        return ap, tuck & (ap <= c["labiodental_max_aperture"])

    sealed = [bool((aperture_and_tuck(s, e)[0] <= c["seal_max_aperture"]).any())
              for s, e in groups["bilabial"]]
    tucked = [bool(aperture_and_tuck(s, e)[1].any()) for s, e in groups["labiodental"]]
    mids = np.array([(s + e) / 2 for s, e in groups["vowel"]])
    mid_sealed = (rig.measure("lip_aperture", evaluate(mids)) <= c["seal_max_aperture"]
                  if mids.size else np.zeros(0, bool))
    nucleus_open = [bool((aperture_and_tuck(s + 0.25 * (e - s), s + 0.75 * (e - s))[0]
                          > c["seal_max_aperture"]).all()) for s, e in groups["vowel"]]
    return {"bilabial_sealed": _rate(np.array(sealed, bool)),
            "labiodental_tucked": _rate(np.array(tucked, bool)),
            "vowel_sealed_midpoint": _rate(np.asarray(mid_sealed, bool)),
            "vowel_open_nucleus": _rate(np.array(nucleus_open, bool))}


def curve_dynamics(curve: Curve, duration: float) -> dict:
    """Peak speed and acceleration, RMS jerk over [0, duration], key count, C1 mismatch."""
    span = max(duration, float(curve.t[-1]) - min(0.0, float(curve.t[0])))
    if len(curve) >= 2:
        h = np.diff(curve.t)
        jerk = segment_jerk(curve)
        rms_jerk = float(np.sqrt(np.sum(jerk**2 * h) / span)) if span > 0 else 0.0
        peak_v = float(segment_peak_speed(curve).max())
        peak_a = float(segment_peak_accel(curve).max())
    else:
        rms_jerk = peak_v = peak_a = 0.0
    mismatch = np.abs(curve.tin[1:-1] - curve.tout[1:-1]) if len(curve) > 2 else np.zeros(0)
    c1_gap = float(mismatch.max()) if mismatch.size else 0.0
    return {
        "keys": len(curve),
        "peak_velocity": peak_v,
        "peak_acceleration": peak_a,
        "rms_jerk": rms_jerk,
        "max_tangent_mismatch": c1_gap,
        "c1": bool(c1_gap <= C1_TOLERANCE),
        "range": [float(curve.v.min()), float(curve.v.max())],
    }


def clip_metrics(clip: Clip, tags: TagTrack, visemes: VisemeSet | None = None) -> dict:
    """All objective metrics of ``clip`` against ``tags`` (a JSON-ready dict): constraints over
    their visemes' spans and at the tags' onsets, contact rates at onsets and (when tags carry
    ``end``) per class over each sound, and the curves' dynamics."""
    visemes = visemes or default_visemes()
    check = check_constraints(clip.curves, tags, visemes)
    by_kind = {}
    for kind in ("absolute", "min", "max", "range"):
        sel = check.kind == kind
        by_kind[kind] = {"checked": int(sel.sum()), "violated": int(check.violated[sel].sum())}
    params = {p: curve_dynamics(clip.curves[p], clip.duration) for p in rig.PARAMETERS}
    summary = check.summary()
    summary["by_kind"] = by_kind
    return {
        "format": "lipsync.metrics",
        "version": 1,
        "method": clip.method,
        "duration": clip.duration,
        "constraints": summary,
        "constraints_at_onset": check_constraints(clip.curves, tags, visemes, spans=False).summary(0),
        **contact_rates(clip, tags, visemes),
        "intervals": interval_rates(clip, tags) if any(t.end is not None for t in tags.tags)
        else None,
        "key_count": clip.key_count,
        "c1": all(m["c1"] for m in params.values()),
        "peak_velocity": max(m["peak_velocity"] for m in params.values()),
        "peak_acceleration": max(m["peak_acceleration"] for m in params.values()),
        "rms_jerk": float(np.sqrt(np.mean([m["rms_jerk"] ** 2 for m in params.values()]))),
        "parameters": params,
    }

