"""Measures of the expressive layer's output: blink rate and duration, head motion range, nods
against pitch accents, jaw travel against loudness. Times in seconds, angles in degrees."""

from __future__ import annotations

import numpy as np

from lipsync_core.curves import evaluate, sample_times
from lipsync_core.speech.boundaries import true_runs

#: A blink is the blink channel above this (fraction of a full close) ...
BLINK_ON = 0.5
#: ... its duration the time it spends above this.
BLINK_EDGE = 0.05
#: Sampling of the measures (frames per second).
FPS = 200.0


def _pearson(x: np.ndarray, y: np.ndarray) -> float | None:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.std(x[ok]) == 0 or np.std(y[ok]) == 0:
        return None
    return float(np.corrcoef(x[ok], y[ok])[0, 1])


def _jaw_over(clip, nuclei) -> np.ndarray:
    """The jaw's widest opening (fraction of full travel) over each nucleus."""
    return np.array([float(np.max(evaluate(clip.curves["jaw_down"],
                                           np.linspace(n.start, max(n.end, n.start + 1e-3), 8))))
                     for n in nuclei])


def expression_metrics(clip, nuclei=None, tags=None, base=None) -> dict:
    """What a clip's expression channels do: blinks (count, per minute, mean duration), head
    range per axis, and, given the voice's ``nuclei`` (`prosody.nuclei`), the correlation of an
    accent with the head's nod at its nucleus (point-biserial r: accent 1/0 against the head's
    pitch at the nucleus minus 0.15 s before) and of each nucleus's loudness with the jaw's
    opening over it (Pearson r; with ``tags``, within each vowel viseme, since vowels differ in
    opening whatever the voice does). With ``base``, the same method's clip without the layer:
    also the correlation of loudness with the jaw opening the layer added (what the voice did
    to the mouth, apart from what the visemes do). Empty for a clip without expression
    channels."""
    if not clip.expression_channels:
        return {}
    t = sample_times(clip.duration, FPS)
    out: dict = {}
    if "blink" in clip.curves:
        b = evaluate(clip.curves["blink"], t)
        events = [r for r in true_runs(b > BLINK_EDGE) if b[r[0]:r[1]].max() >= BLINK_ON]
        minutes = clip.duration / 60.0
        out["blinks"] = {"count": len(events),
                         "per_minute": len(events) / minutes if minutes > 0 else None,
                         "mean_duration": (float(np.mean([(r[1] - r[0]) / FPS for r in events]))
                                           if events else None)}
    out["head_range"] = {name: float(np.ptp(evaluate(clip.curves[name], t)))
                         for name in ("head_pitch", "head_yaw", "head_roll") if name in clip.curves}
    if nuclei:
        visemes = [tags.tags[n.tag].viseme for n in nuclei] if tags is not None else None
        at = np.array([n.start for n in nuclei])
        accent = np.array([1.0 if n.accent else 0.0 for n in nuclei])
        if "head_pitch" in clip.curves:
            hp = clip.curves["head_pitch"]
            nod = evaluate(hp, at) - evaluate(hp, at - 0.15)
            out["nod_accent_r"] = _pearson(accent, nod)
        jaw = _jaw_over(clip, nuclei)
        loud = np.array([n.loudness for n in nuclei])
        if base is not None:
            out["jaw_change_loudness_r"] = _pearson(loud, jaw - _jaw_over(base, nuclei))
        # within each vowel: an /a/ opens wider than an /i/ whatever the voice does
        if visemes is not None:
            for v in set(visemes):
                sel = np.array([x == v for x in visemes])
                jaw[sel] -= jaw[sel].mean()
                loud[sel] -= loud[sel].mean()
        out["jaw_loudness_r"] = _pearson(loud, jaw)
    return out
