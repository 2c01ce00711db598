"""Alignment accuracy against ground truth: a synthesizer's own phone times are exact for its
audio (espeak-ng's phoneme events, Festival's segments), so synthesizing a sentence, aligning the
audio back and comparing the phones measures the aligner. Phone sequences may differ (a voice's
pronunciations are not the CMU dictionary's), so they are matched by edit distance and onsets
compared on identical phonemes only."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.speech.align import align
from lipsync_core.speech.tts import say
from lipsync_core.tags import TagTrack


@dataclass
class SentenceResult:
    text: str
    duration: float                   # s of audio
    recovered: bool                   # aligned, and the aligned words equal the transcript
    error: str | None                 # why not, if not
    onset_errors: np.ndarray          # |aligned onset - true onset| (s) of matched phones
    matched: int                      # phones matched identically
    truth_phones: int
    align_seconds: float = 0.0
    truth: list = field(default_factory=list)  # the true phones (tts.Phone), silences left out
    tags: TagTrack | None = None              # the aligned tags, when recovered
    audio: np.ndarray | None = None           # the noisy audio that was aligned (float)
    sample_rate: int = 16000


def match_phones(truth: list[str], hyp: list[str]) -> list[tuple[int, int]]:
    """Index pairs (truth, hyp) of identical phonemes on a minimum-edit-distance path."""
    n, m = len(truth), len(hyp)
    d = np.zeros((n + 1, m + 1), dtype=np.int32)
    d[:, 0] = np.arange(n + 1)
    d[0, :] = np.arange(m + 1)
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            sub = d[i - 1, j - 1] + (0 if truth[i - 1] == hyp[j - 1] else 1)
            d[i, j] = min(sub, d[i - 1, j] + 1, d[i, j - 1] + 1)
    pairs = []
    i, j = n, m
    while i > 0 and j > 0:
        same = truth[i - 1] == hyp[j - 1]
        if d[i, j] == d[i - 1, j - 1] + (0 if same else 1):
            if same:
                pairs.append((i - 1, j - 1))
            i, j = i - 1, j - 1
        elif d[i, j] == d[i - 1, j] + 1:
            i -= 1
        else:
            j -= 1
    return pairs[::-1]


def add_noise(audio: np.ndarray, snr_db: float, seed: int = 0) -> np.ndarray:
    """White noise at ``snr_db`` below the signal's RMS (float samples)."""
    rms = float(np.sqrt(np.mean(audio**2))) or 1.0
    rng = np.random.default_rng(seed)
    return audio + rng.normal(0.0, rms * 10 ** (-snr_db / 20), audio.shape)


def evaluate_sentence(text: str, snr_db: float = 30.0, seed: int = 0, engine: str = "espeak",
                      voice: str | None = None) -> SentenceResult:
    """Synthesize ``text`` with ``engine`` and ``voice`` (`tts.say`'s), add noise at ``snr_db``,
    align it back and compare with the truth."""
    import time

    speech = say(text, voice=voice, engine=engine)
    audio = add_noise(speech.audio / 32768.0, snr_db, seed)
    truth = [p for p in speech.phones if p.phoneme != "SIL"]
    duration = len(audio) / speech.sample_rate
    t0 = time.perf_counter()
    try:
        result = align(audio, speech.sample_rate, text)
    except InputError as e:
        return SentenceResult(text, duration, False, e.message, np.zeros(0), 0, len(truth),
                              time.perf_counter() - t0, truth, None, audio, speech.sample_rate)
    elapsed = time.perf_counter() - t0
    hyp = [p for p in result.phones if p.phoneme != "SIL"]
    pairs = match_phones([p.phoneme for p in truth], [p.phoneme for p in hyp])
    errors = np.array([abs(hyp[j].start - truth[i].start) for i, j in pairs])
    return SentenceResult(text, duration, True, None, errors, len(pairs), len(truth), elapsed, truth,
                          result.tags, audio, speech.sample_rate)


def bilabial_hits(truth: list, intervals: list[tuple[float, float]]) -> tuple[int, int]:
    """(hits, count): true P/B/M phones whose midpoint falls inside one of ``intervals`` (s)."""
    mids = [(p.start + p.end) / 2 for p in truth if p.phoneme in ("P", "B", "M")]
    hits = sum(any(a <= m < b for a, b in intervals) for m in mids)
    return hits, len(mids)


def viseme_intervals(tags: TagTrack, viseme: str) -> list[tuple[float, float]]:
    """[onset, end) of every tag of ``viseme`` (end: the tag's end, else the next tag's onset)."""
    out = []
    for i, t in enumerate(tags.tags):
        if t.viseme == viseme:
            nxt = tags.tags[i + 1].time if i + 1 < len(tags.tags) else tags.duration
            out.append((t.time, t.end if t.end is not None else nxt))
    return out


def summarize(results: list[SentenceResult]) -> dict:
    """Word recovery rate (share of sentences), mean and 95th percentile onset error (s)."""
    errors = np.concatenate([r.onset_errors for r in results]) if results else np.zeros(0)
    return {
        "sentences": len(results),
        "recovered": sum(r.recovered for r in results),
        "recovery_rate": (sum(r.recovered for r in results) / len(results)) if results else 0.0,
        "phones_matched": int(sum(r.matched for r in results)),
        "phones_truth": int(sum(r.truth_phones for r in results)),
        "onset_mae": float(errors.mean()) if errors.size else float("nan"),
        "onset_p95": float(np.percentile(errors, 95)) if errors.size else float("nan"),
        "audio_seconds": float(sum(r.duration for r in results)),
        "align_seconds": float(sum(r.align_seconds for r in results)),
    }
