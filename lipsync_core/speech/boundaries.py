"""Stop boundaries from the audio: a stop starts where its closure starts, and a closure is quiet.

The forced aligner's 10 ms frames and its acoustic models put a stop's onset where the models
switch, which is often tens of milliseconds into the neighbouring vowel (or, after a pause, deep
in the silence). The lips of a /b/ are shut from the start of the closure, so that is where its
tag must begin. Here an aligned stop whose onset lies in sound (not in a closure) moves forward
to the first quiet run after it: 5 ms frames of the 1-4 kHz band, where a voiced closure's
murmur does not reach, within ``MAX_SHIFT`` (150 ms), provided the run ends (the release) inside
the stop's own sound, or the stop comes before a pause (its closure may run into it). After a
pause a stop starts no more than ``MAX_CLOSURE`` before its release, as for synthesized speech,
however early the aligner put it. Onsets only move later: an onset already in a closure, or
audio with no closure, stays as aligned.

Measured on the 46 sentences of benchmarks/sentences.txt (stops' mean |onset error| against
the truth, before -> after): espeak-ng at 30 dB SNR 14.3 -> 9.5 ms, Festival slt 10.2 -> 10.8 ms,
Festival kal 15.2 -> 17.1 ms: the rule helps where the aligner is early, and costs a few ms on a
voice whose segment boundaries sit before the acoustic closure. Times are seconds.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lipsync_core.speech.tts import MAX_CLOSURE, STOPS
from lipsync_core.tags import MIN_GAP

FRAME = 0.005      # s
#: How far (s) an onset may move from the aligner's, either way.
MAX_SHIFT = 0.15
#: A frame is quiet below this fraction of the utterance's loud frames (90th percentile).
QUIET_RATIO = 0.05
#: A closure is at least this long (s).
MIN_CLOSURE = 0.015


#: The band (Hz) whose energy marks a closure: a vowel's upper formants live here, while a voiced
#: closure's murmur (below ~500 Hz) does not reach it.
BAND = (1000.0, 4000.0)


def frame_energy(x: np.ndarray, sample_rate: int) -> np.ndarray:
    """RMS per `FRAME` of the audio's `BAND` (a Hann-windowed spectrum of two frames' length)."""
    n = max(1, int(round(FRAME * sample_rate)))
    frames = len(x) // n
    if frames < 2:
        return np.zeros(0)
    win = 2 * n
    pad = np.concatenate([np.zeros(n // 2), np.asarray(x, dtype=np.float64), np.zeros(win)])
    idx = np.arange(frames)[:, None] * n + np.arange(win)[None, :]
    spec = np.abs(np.fft.rfft(pad[idx] * np.hanning(win), axis=1)) ** 2
    freqs = np.fft.rfftfreq(win, 1.0 / sample_rate)
    band = (freqs >= BAND[0]) & (freqs <= BAND[1])
    return np.sqrt(spec[:, band].mean(axis=1))


def percentile(x: np.ndarray, q: float) -> float:
    """``np.percentile(x, q)`` (linear between the order statistics), without importing
    numpy.ma as np.percentile does (~35 ms of a one-line `lipsync align`)."""
    s = np.sort(np.asarray(x, dtype=float))
    pos = q / 100.0 * (len(s) - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, len(s) - 1)
    return float(s[lo] + (s[hi] - s[lo]) * (pos - lo))


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where the boolean ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def release_after(quiet: np.ndarray, start: float, end: float) -> float | None:
    """The burst (s) of a stop whose closure begins at or after ``start``: the first loud frame
    after the first quiet one, if it comes before ``end``; None where the sound shows no
    closure."""
    i, j = int(start / FRAME), min(int(end / FRAME), len(quiet))
    seg = quiet[i:j]
    q = np.flatnonzero(seg)
    if not q.size:
        return None
    loud = np.flatnonzero(~seg[q[0]:])
    return (i + q[0] + loud[0]) * FRAME if loud.size else None


def refine_stops(phones: list, x: np.ndarray, sample_rate: int = 16000) -> list:
    """``phones`` (objects with phoneme, start, end; in order, silences included as "SIL") with
    every stop's onset moved to its closure's start where the audio shows one; the phone before
    it ends there. Phones with a ``release`` field get the burst that ends the closure
    (`release_after`). Returns new phone objects; the input is not changed."""
    energy = frame_energy(np.asarray(x, dtype=np.float64), sample_rate)
    if not energy.size:
        return list(phones)
    floor = QUIET_RATIO * percentile(energy, 90.0)
    quiet = energy < floor
    min_frames = int(round(MIN_CLOSURE / FRAME))
    runs = [r for r in true_runs(quiet) if r[1] - r[0] >= min_frames]
    out = list(phones)
    for k, p in enumerate(out):
        if p.phoneme not in STOPS or k == 0:
            continue
        prev = out[k - 1]
        lo_t = max(prev.start + MIN_GAP, p.start - MAX_SHIFT)
        hi_t = min(p.end - MIN_GAP, p.start + MAX_SHIFT)
        lo, hi = int(np.ceil(lo_t / FRAME)), int(hi_t / FRAME)
        if hi <= lo:
            continue
        here = int(p.start / FRAME)
        if prev.phoneme == "SIL":
            # after a pause the closure is silent like the pause: it starts no more than
            # MAX_CLOSURE before the release (the first loud frame after the aligned onset)
            loud = np.flatnonzero(~quiet[here:int(p.end / FRAME)])
            if not loud.size:
                continue
            start = min(max(p.start, (here + loud[0]) * FRAME - MAX_CLOSURE), p.end - MIN_GAP)
        else:
            # the aligner puts the onset early, in the sound before; the closure is the first
            # quiet run after it, which must end (the release) inside the stop's own sound
            if quiet[min(here, len(quiet) - 1)]:
                continue
            run = next((r for r in runs if here < r[0] <= hi), None)
            final = k + 1 == len(out) or out[k + 1].phoneme == "SIL"  # its closure runs into a pause
            if run is None or (run[1] * FRAME >= p.end - MIN_GAP and not final):
                continue
            start = min(max(run[0] * FRAME, lo_t), hi_t)
        if abs(start - p.start) < 1e-9:
            continue
        out[k - 1] = replace(prev, end=start)
        out[k] = replace(p, start=start)
    if out and hasattr(out[0], "release"):
        out = [replace(p, release=release_after(quiet, p.start, p.end)) if p.phoneme in STOPS else p
               for p in out]
    return out
