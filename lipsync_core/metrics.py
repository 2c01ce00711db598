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


def _classes_of(tags: TagTrack, visemes: VisemeSet) -> list[str | None]:
    """Each tag's phonetic class (bilabial, labiodental, vowel or None): its phoneme's, or for a
    tag without one its viseme's where all the viseme's phonemes share a class (PP, FF, vowels)."""
    classes = phoneme_classes()
    by_viseme = {}
    for name, vis in visemes.visemes.items():
        found = {c for c, members in classes.items() for p in vis.phonemes if p in members}
        by_viseme[name] = found.pop() if len(found) == 1 and all(
            any(p in m for m in classes.values()) for p in vis.phonemes) else None
    out = []
    for tag in tags.tags:
        ph = normalize_phoneme(tag.phoneme) if tag.phoneme else None
        if ph is not None:
            out.append(next((c for c, members in classes.items() if ph in members), None))
        else:
            out.append(by_viseme.get(tag.viseme))
    return out


def _held_rate(shares: list[float]) -> dict:
    """A contact's rate (held at some instant) and how long it was held: the median share of the
    sound, and how many sounds held it over at least half of it."""
    s = np.array(shares, dtype=float)
    out = _rate(s > 0)
    half = s >= 0.5 - 1e-9
    out["median_share"] = float(np.median(s)) if s.size else None
    out["held_half"] = {"hits": int(half.sum()), "rate": float(half.mean()) if s.size else None}
    return out


def contact_shares(clip: Clip | Callable[[np.ndarray], Mapping[str, np.ndarray]], tags: TagTrack,
                   visemes: VisemeSet | None = None) -> dict[str, list]:
    """Per sound of each class, over its interval (`intervals.sound_interval`, sampled every
    `INTERVAL_STEP`): ``bilabial``, the share of each P/B/M's sound with the lips shut (0-1);
    ``labiodental``, of each F/V's with the lower lip tucked; ``vowel_mid_sealed``, whether each
    vowel's lips are shut at its midpoint; ``vowel_nucleus_open``, whether it is open over its
    middle half. ``clip`` may be any function of times (s) -> parameter -> values."""
    evaluate = clip.evaluate if isinstance(clip, Clip) else clip
    c = rig.CONTACTS
    groups: dict[str, list[tuple[float, float]]] = {"bilabial": [], "labiodental": [], "vowel": []}
    for i, cls in enumerate(_classes_of(tags, visemes or default_visemes())):
        if cls in groups:
            groups[cls].append(sound_interval(tags, i))

    def aperture_and_tuck(s: float, e: float):
        x = np.arange(s, max(e, s) + 1e-12, INTERVAL_STEP)
        v = evaluate(x)
        ap = rig.measure("lip_aperture", v)
        tuck = v["lower_lip_in"] >= c["labiodental_min_lower_lip_in"]
        return ap, tuck & (ap <= c["labiodental_max_aperture"])

    mids = np.array([(s + e) / 2 for s, e in groups["vowel"]])
    return {
        "bilabial": [float((aperture_and_tuck(s, e)[0] <= c["seal_max_aperture"]).mean())
                     for s, e in groups["bilabial"]],
        "labiodental": [float(aperture_and_tuck(s, e)[1].mean()) for s, e in groups["labiodental"]],
        "vowel_mid_sealed": (rig.measure("lip_aperture", evaluate(mids)) <= c["seal_max_aperture"]).tolist()
        if mids.size else [],
        "vowel_nucleus_open": [bool((aperture_and_tuck(s + 0.25 * (e - s), s + 0.75 * (e - s))[0]
                                     > c["seal_max_aperture"]).all()) for s, e in groups["vowel"]],
    }


def interval_rates(clip: Clip | Callable[[np.ndarray], Mapping[str, np.ndarray]], tags: TagTrack,
                   visemes: VisemeSet | None = None) -> dict:
    """Per phonetic class (``data/phoneme_classes.toml``; a tag without a phoneme by its
    viseme's), over each tag's sound (`intervals.sound_interval`: to its end, or to the next tag,
    or into a pause no further than `intervals.OPEN_SOUND`), from `contact_shares`:

    - ``bilabial_sealed``: P/B/M whose lips seal at some instant of the sound, with
      ``median_share`` (the median share of each sound the lips are shut, 0-1) and ``held_half``
      (the sounds shut over at least half of it): a seal must be seen, not only reached;
    - ``labiodental_tucked``: F/V whose lower lip is tucked, lips close, at some instant (and
      for how long, as above);
    - ``vowel_sealed_midpoint``: vowels whose lips are sealed at the sound's midpoint (lower is
      better); ``vowel_open_nucleus``: vowels open over the whole middle half."""
    s = contact_shares(clip, tags, visemes)
    return {"bilabial_sealed": _held_rate(s["bilabial"]),
            "labiodental_tucked": _held_rate(s["labiodental"]),
            "vowel_sealed_midpoint": _rate(np.array(s["vowel_mid_sealed"], bool)),
            "vowel_open_nucleus": _rate(np.array(s["vowel_nucleus_open"], bool))}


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


def constraint_report(check, clip: Clip) -> dict:
    """`ConstraintCheck.summary` with the requirements (seals, lip-teeth contacts, openings:
    the visemes' ``requires``) counted apart from the other constraints, which a velocity limit
    may trade by design, and the limit named (travel/s per parameter, its mode; None: off)."""
    out = check.summary()
    opts = (clip.meta.get("options") or {}) if isinstance(clip.meta, dict) else {}
    limits = {p: v for p, v in (opts.get("max_velocity") or {}).items() if v != "inf"}
    out["velocity_limit"] = ({"per_parameter": limits, "mode": opts.get("velocity_mode")}
                             if limits else None)
    return out


def limit_words(c: dict) -> str:
    """The velocity limit a `constraint_report` names, in words ('contact mode at 5/s')."""
    lim = c.get("velocity_limit")
    if not lim:
        return "no velocity limit"
    values = sorted(set(lim["per_parameter"].values()))
    shown = f"{values[0]:g}/s" if len(values) == 1 else "per parameter"
    return f"{lim['mode']} mode at {shown}"


def clip_metrics(clip: Clip, tags: TagTrack, visemes: VisemeSet | None = None) -> dict:
    """All objective metrics of ``clip`` against ``tags`` (a JSON-ready dict, ``lipsync.metrics``
    version 2): the constraints over their visemes' spans, requirements apart (`constraint_report`);
    the contact rates and how long each was held over each sound (`interval_rates`); the same at
    the tags' onset instants, labelled so (``at_onset``: the paper's reading); the curves'
    dynamics."""
    visemes = visemes or default_visemes()
    check = check_constraints(clip.curves, tags, visemes)
    by_kind = {}
    for kind in ("absolute", "min", "max", "range"):
        sel = check.kind == kind
        by_kind[kind] = {"checked": int(sel.sum()), "violated": int(check.violated[sel].sum())}
    params = {p: curve_dynamics(clip.curves[p], clip.duration) for p in rig.PARAMETERS}
    summary = constraint_report(check, clip)
    summary["by_kind"] = by_kind
    return {
        "format": "lipsync.metrics",
        "version": 2,
        "method": clip.method,
        "duration": clip.duration,
        "constraints": summary,
        "contacts": interval_rates(clip, tags, visemes),
        "at_onset": {
            "constraints": check_constraints(clip.curves, tags, visemes, spans=False).summary(0),
            **contact_rates(clip, tags, visemes),
        },
        "key_count": clip.key_count,
        "c1": all(m["c1"] for m in params.values()),
        "peak_velocity": max(m["peak_velocity"] for m in params.values()),
        "peak_acceleration": max(m["peak_acceleration"] for m in params.values()),
        "rms_jerk": float(np.sqrt(np.mean([m["rms_jerk"] ** 2 for m in params.values()]))),
        "parameters": params,
    }
