"""The free phone decode of a recording and what the aligner's checks take from it.

pocketsphinx's allphone search lets any phone follow any (weighted by the en-us phone language
model), so its path is the best account of the audio that obeys no transcript. The log-likelihood
ratio between a forced alignment and that decode over the same frames is the "goodness of
pronunciation" the aligner tests a transcript with: near 0 where the transcript's phones explain
the audio as well as any phones do, far under it where they do not. Both decoders score a frame
against the best senone they computed for it, on one scale (pocketsphinx's log base 1.0001, per
10 ms frame: a right transcript's phones score within a few units of the decode's), and a noisy
room, which lowers both, cancels out. The aligner computes only its own states' senones, which
is why its score alone (rule `gop_scale`) tells a wrong transcript from a poor recording less well.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from lipsync_core.speech.audio import to_int16
from lipsync_core.speech.forked import Forked, can_fork
from lipsync_core.speech.sphinx import FRAME, new_decoder
from lipsync_core.visemes import CMU_PHONEMES

#: pocketsphinx reports a segment's acoustic score as a probability; its log base.
LOG_BASE = 1.0001
#: The decode's settings: the language-model weight keeps it from chattering (many one-frame
#: phones, which the checks would count as phones absorbed), measured on the alignment
#: benchmark's sentences; a narrower beam (1e-10, a third cheaper) collapsed a 7 s natural
#: recording into one 5.8 s phone.
LOOP = {"lw": 2.0, "beam": 1e-20, "pbeam": 1e-20}
#: A speech phone of the decode longer than this (s) means its search lost the path: decoded again
#: with WIDE_BEAM.
COLLAPSED = 1.0
WIDE_BEAM = 1e-40
_SPEECH = frozenset(CMU_PHONEMES) - {"SIL"}


@dataclass(frozen=True)
class LoopPhone:
    """One phone (or pause: SIL, a noise filler) of the free decode: frames of 10 ms."""

    name: str
    start: int
    frames: int
    score: float  # per frame, log base LOG_BASE, relative to the frame's best computed senone

    @property
    def speech(self) -> bool:
        return self.name in _SPEECH


def decoder(**settings):
    """A fresh phone-loop decoder (``settings``: pocketsphinx options). The phone search needs no
    word dictionary; a one-word one keeps pocketsphinx from loading all 130k words (~0.15 s)."""
    import pocketsphinx

    model = os.path.join(os.path.dirname(pocketsphinx.__file__), "model", "en-us", "en-us-phone.lm.bin")
    return new_decoder("a AH\n", allphone=model, lm=None, backtrace=True, **settings)


def phone_loop(x: np.ndarray, settings: dict | None = None) -> list[LoopPhone]:
    """The free phone decode of ``x`` (float, 16 kHz mono), in order (``settings``: pocketsphinx
    options, `LOOP` by default)."""
    settings = settings or LOOP
    out = _decode(x, settings)
    if any(p.speech and p.frames * FRAME > COLLAPSED for p in out):
        out = _decode(x, {**settings, "beam": WIDE_BEAM, "pbeam": WIDE_BEAM})
    return out


class PendingLoop:
    """`phone_loop` of some audio begun in a forked child process (`start_phone_loop`): call it
    for the result, or `cancel` it."""

    def __init__(self, x: np.ndarray):
        self._x = x
        self._job = Forked(phone_loop, x) if _can_fork() else None

    @property
    def _pid(self) -> int | None:
        """The child's process id while it runs (None where none was forked, or it is done)."""
        return self._job._pid if self._job is not None else None

    def __call__(self) -> list[LoopPhone]:
        return self._job.result() if self._job is not None else phone_loop(self._x)

    def decodes(self, x: np.ndarray) -> bool:
        """Whether this is the decode of ``x``."""
        return x is self._x or (x.shape == self._x.shape and bool(np.array_equal(x, self._x)))

    def cancel(self) -> None:
        if self._job is not None:
            self._job.cancel()


def _can_fork() -> bool:
    """Where a fork is safe (`lipsync_core.speech.forked.can_fork`), with a second CPU this process may
    run on."""
    return can_fork() and len(os.sched_getaffinity(0)) > 1


def start_phone_loop(x: np.ndarray) -> PendingLoop:
    """`phone_loop` of ``x`` begun now, in a forked child process where that is safe (`_can_fork`),
    so that it runs beside the alignment.
    pocketsphinx holds the GIL while it decodes, so a thread would not overlap, and the decode
    costs ~0.07 s per second of audio, as much as the alignment. Anywhere else, or if the child
    fails, the decode runs when its result is asked for."""
    return PendingLoop(x)


def _decode(x: np.ndarray, settings: dict) -> list[LoopPhone]:
    dec = decoder(**settings)
    dec.start_utt()
    dec.process_raw(to_int16(x).tobytes(), full_utt=True)
    dec.end_utt()
    out = []
    for s in dec.seg():
        frames = s.end_frame - s.start_frame + 1
        score = math.log(max(s.ascore, 1e-300)) / math.log(LOG_BASE)
        out.append(LoopPhone(s.word, s.start_frame, frames, score / max(frames, 1)))
    return out


def frame_scores(loop: list[LoopPhone], frames: int | None = None) -> np.ndarray:
    """The free decode's score of each 10 ms frame (NaN where it says nothing), over ``frames``
    frames (default: up to the decode's last)."""
    if frames is None:
        frames = max((p.start + p.frames for p in loop), default=0)
    out = np.full(frames, np.nan)
    for p in loop:
        out[p.start:min(p.start + p.frames, frames)] = p.score
    return out


def llr(gop: float, start: float, end: float, scores: np.ndarray) -> float | None:
    """A stretch's log-likelihood ratio per frame against the free decode: its forced score per
    frame (``gop``) less the decode's mean over the same frames (``start``/``end`` in s), or
    None where the decode has no frames there."""
    a, b = int(round(start / FRAME)), int(round(end / FRAME))
    ref = scores[a:b]
    ref = ref[~np.isnan(ref)]
    return float(gop - ref.mean()) if ref.size else None


def speech_spanned(loop: list[LoopPhone], start: float, end: float) -> int:
    """How many of the free decode's speech phones overlap ``start``-``end`` (s)."""
    return int(speech_spanned_each(loop, [start], [end])[0])


def speech_spanned_each(loop: list[LoopPhone], starts, ends) -> np.ndarray:
    """`speech_spanned` for each stretch ``starts[i]``-``ends[i]`` (s) at once."""
    # the decode's phones are in order and do not overlap: a stretch overlaps those that start
    # before it ends less those that end before it starts
    speech = [p for p in loop if p.speech]
    first = np.array([p.start for p in speech])
    after = np.array([p.start + p.frames for p in speech])
    a = np.round(np.asarray(starts, float) / FRAME)
    b = np.round(np.asarray(ends, float) / FRAME)
    return np.searchsorted(first, b, side="left") - np.searchsorted(after, a, side="right")
