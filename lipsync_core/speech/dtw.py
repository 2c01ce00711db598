"""Alignment of a recording in any language espeak-ng speaks, by dynamic time warping.

espeak-ng speaks the transcript in the recording's language, with exact phone times (`tts.say`);
both signals become cepstra (MFCCs 1-8, the spectral envelope's coarse shape, mean and variance
normalized per utterance so that a voice's timbre and level matter less; more coefficients and
deltas matched a different voice worse, benchmarks/dtw_alignment.py), dynamic time warping
finds the cheapest monotone match of their frames, and each phone's onset and end are carried
across the match. This is aeneas's approach taken to phones.

Plausibility: the match's mean distance against that of the same rendering played backwards
(``ratio``): the same sounds out of order. A transcript the recording says fits its rendering
in order far better than backwards (ratio well under 1); another sentence, or another language,
fits about as well either way (near 1). The distance alone depends too much on the two voices.
A recording in another language than the one named: the transcript read by a few other
languages' rules (`RIVALS`) is matched too, and one that fits clearly better than the named
language's reading (by `RIVAL_MARGIN`) refuses the alignment, naming it.

English keeps pocketsphinx (`align`), which knows English phones; this is for the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.tags import MIN_GAP, TagTrack, build_track
from lipsync_core.visemes import VisemeSet

HOP = 0.01  # s between cepstral frames
WINDOW = 0.025  # s
N_MELS = 26
N_CEPS = 8
#: The filterbank's top (Hz). A recording with an empty upper band (a telephone line, 8 kHz
#: audio: `audio.empty_above`) is compared with the rendering below that band's edge only, on
#: both sides: through a telephone line the full band let a wrong --lang pass 15 of 40 times
#: against 7 of 40 at 30 dB, and cut at the edge 7 of 40 again (benchmarks/dtw_alignment.py
#: --telephone).
TOP_HZ = 7600.0
#: ``ratio`` above which a transcript is refused (benchmarks/dtw_alignment.py: right and wrong
#: transcripts on voices unlike espeak's).
MAX_RATIO = 0.95
#: Languages whose reading of the transcript competes with the named one's.
RIVALS = ("en-us", "fr", "de", "es", "it", "pt", "nl", "pl")
#: A rival must fit this much better (its ratio this much lower) to refuse the named language.
RIVAL_MARGIN = 0.1


@dataclass
class DtwAlignment:
    """Tags for the recording, the match's mean frame distance, that distance against the
    reversed rendering's (``ratio``) and the rendering's voice."""

    tags: TagTrack
    cost: float
    ratio: float
    voice: str
    path: np.ndarray  # (k x 2) frame pairs (recording, rendering)
    rivals: dict[str, float]  # other languages' readings: their ratios


def _mel_filters(sr: int, n_fft: int, n_mels: int, top: float = TOP_HZ) -> np.ndarray:
    def mel(f):
        return 2595.0 * np.log10(1.0 + f / 700.0)

    def hz(m):
        return 700.0 * (10 ** (m / 2595.0) - 1.0)

    edges = hz(np.linspace(mel(60.0), mel(min(top, sr / 2)), n_mels + 2))
    bins = np.fft.rfftfreq(n_fft, 1.0 / sr)
    lo, mid, hi = edges[:-2, None], edges[1:-1, None], edges[2:, None]
    return np.maximum(0.0, np.minimum((bins - lo) / (mid - lo), (hi - bins) / (hi - mid)))


def _dct_rows(n: int, count: int) -> np.ndarray:
    """Rows 1..``count`` of the orthonormal DCT-II of size ``n`` (scipy.fft's ``dct(norm="ortho")``
    without importing scipy.fft, ~0.2 s of a one-line `lipsync align --lang`)."""
    k = np.arange(1, count + 1)[:, None]
    return np.sqrt(2.0 / n) * np.cos(np.pi * k * (2 * np.arange(n)[None, :] + 1) / (2 * n))


def mfcc(audio: np.ndarray, sr: int, hop: float = HOP, top: float = TOP_HZ) -> np.ndarray:
    """(frames x N_CEPS) cepstra 1..N_CEPS of mono ``audio`` at ``sr`` Hz, one frame per ``hop``
    s, each normalized to mean 0 and variance 1 over the utterance, from a mel filterbank up to
    ``top`` Hz."""
    x = np.asarray(audio, dtype=np.float64)
    if x.size and np.abs(x).max() > 1.5:
        x = x / 32768.0
    x = np.append(x[:1], x[1:] - 0.97 * x[:-1])
    win, step = int(round(WINDOW * sr)), int(round(hop * sr))
    n_fft = 1 << (win - 1).bit_length()
    frames = max(1, 1 + (len(x) - win) // step) if len(x) >= win else 1
    x = np.pad(x, (0, max(0, (frames - 1) * step + win - len(x))))
    idx = np.arange(win)[None, :] + step * np.arange(frames)[:, None]
    spec = np.abs(np.fft.rfft(x[idx] * np.hamming(win), n_fft)) ** 2
    logmel = np.log(spec @ _mel_filters(sr, n_fft, N_MELS, top).T + 1e-10)
    c = logmel @ _dct_rows(N_MELS, N_CEPS).T  # c0 (level) left out
    return (c - c.mean(axis=0)) / np.maximum(c.std(axis=0), 1e-8)


def dtw_path(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """The cheapest monotone match of the rows of ``a`` and ``b`` (steps (1,0), (0,1), (1,1),
    the diagonal at no extra weight) under Euclidean distance: the (k x 2) index pairs from
    (0, 0) to the two ends, and the mean distance along it. Anti-diagonals are filled at once."""
    n, m = len(a), len(b)
    cost = np.sqrt(np.maximum(((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * a @ b.T), 0.0))
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for s in range(2, n + m + 1):  # cells (i, j), 1-based, with i + j == s
        i = np.arange(max(1, s - m), min(n, s - 1) + 1)
        j = s - i
        acc[i, j] = cost[i - 1, j - 1] + np.minimum(np.minimum(acc[i - 1, j - 1], acc[i - 1, j]),
                                                    acc[i, j - 1])
    path = [(n - 1, m - 1)]
    i, j = n, m
    while (i, j) != (1, 1):
        steps = ((acc[i - 1, j - 1], i - 1, j - 1), (acc[i - 1, j], i - 1, j), (acc[i, j - 1], i, j - 1))
        _, i, j = min((v, p, q) for v, p, q in steps if p >= 1 and q >= 1)
        path.append((i - 1, j - 1))
    path = np.array(path[::-1])
    return path, float(cost[path[:, 0], path[:, 1]].mean())


def carry_times(path: np.ndarray, times: np.ndarray, hop: float = HOP) -> np.ndarray:
    """Times (s) on the rendering's clock -> the recording's, through the match: each rendering
    frame's recording frames averaged, interpolated between frames, kept monotone."""
    rec, ren = path[:, 0].astype(float), path[:, 1]
    frames = np.arange(ren.max() + 1)
    sums = np.bincount(ren, weights=rec, minlength=len(frames))
    counts = np.bincount(ren, minlength=len(frames))
    mapped = np.maximum.accumulate(sums / np.maximum(counts, 1))
    # a frame's centre is at (k + 0.5) hop on both clocks
    return (np.interp(np.asarray(times) / hop - 0.5, frames, mapped) + 0.5) * hop


def _ratio(rec: np.ndarray, ren: np.ndarray) -> tuple[np.ndarray, float, float]:
    path, cost = dtw_path(rec, ren)
    return path, cost, cost / max(dtw_path(rec, ren[::-1])[1], 1e-12)


def align_dtw(samples: np.ndarray, sample_rate: int, text: str, voice: str,
              visemes: VisemeSet | None = None, max_ratio: float = MAX_RATIO,
              force: bool = False, rivals: tuple[str, ...] = RIVALS) -> DtwAlignment:
    """Tags for a recording (mono samples at ``sample_rate`` Hz) of ``text`` in espeak-ng
    ``voice``'s language (see the module). A ``ratio`` over ``max_ratio``, or a rival language
    that fits better, raises InputError (the transcript, or its language, does not fit the
    recording) unless ``force``."""
    from lipsync_core.speech.audio import empty_above  # off start-up: 35 ms
    from lipsync_core.speech.tts import say

    speech = say(text, voice=voice, sample_rate=sample_rate, visemes=visemes)
    top = min(TOP_HZ, empty_above(samples, sample_rate) or TOP_HZ)
    rec = mfcc(samples, sample_rate, top=top)
    path, cost, ratio = _ratio(rec, mfcc(speech.audio, sample_rate, top=top))
    if ratio > max_ratio and not force:
        raise InputError(f"the recording does not match the transcript as espeak-ng {voice} speaks it: "
                         f"it fits the rendering in order hardly better than backwards (ratio "
                         f"{ratio:.2f}, limit {max_ratio:.2f}; another sentence, or another language "
                         "than --lang?); --force keeps it", "--text")
    own = voice.lower().split("+")[0]
    others = {r: _ratio(rec, mfcc(say(text, voice=r, sample_rate=sample_rate, visemes=visemes).audio,
                                  sample_rate, top=top))[2]
              for r in rivals if not (own == r or own.startswith(r + "-") or r.startswith(own + "-"))}
    best = min(others, key=others.get) if others else None
    if best is not None and others[best] < ratio - RIVAL_MARGIN and not force:
        raise InputError(f"the recording fits the transcript read as {best} (ratio {others[best]:.2f}) "
                         f"better than as {voice} ({ratio:.2f}): is --lang right?; --force keeps it",
                         "--lang")
    duration = len(samples) / sample_rate
    entries = []
    tags = speech.tags.tags
    starts = carry_times(path, np.array([t.time for t in tags]))
    ends = carry_times(path, np.array([t.end if t.end is not None else t.time for t in tags]))
    last = -np.inf
    for t, a, b in zip(tags, starts, ends, strict=True):
        a = max(float(a), last + 1.001 * MIN_GAP)  # a match can fold two onsets onto one frame
        if a > duration - MIN_GAP and entries:
            break
        last = a = round(a, 6)
        e = {"time": a, "viseme": t.viseme, "end": round(float(min(max(b, a), duration)), 6)}
        if t.phoneme:
            e["phoneme"] = t.phoneme
        if t.word:
            e["word"] = t.word
        entries.append(e)
    track = build_track(entries, duration, visemes, source=f"dtw against espeak-ng {voice}")
    return DtwAlignment(track, cost, ratio, voice, path, others)
