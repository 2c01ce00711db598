"""Tags from audio alone: pocketsphinx's phone-loop recognizer (allphone search over the en-us
phone language model), the way Rhubarb Lip Sync's phonetic recognizer works.

Without a transcript nothing says which phones were meant, so each recognized phone carries its
own confidence, exp(score / `lipsync_core.speech.transcript_checks.GOP_SCALE`), its acoustic score per
frame against the best senone the search computed for the frame (1 where the phone is the best
account of its frames; the aligner's words are rated against this decode), and the tags have
no words. Stops start at their closure as in the aligner (`lipsync_core.speech.boundaries`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lipsync_core.speech.align import (
    FRAME,
    GOP_SCALE,
    MIN_SILENCE,
    AlignedPhone,
    Alignment,
    tags_from_phones,
)
from lipsync_core.speech.audio import read_audio, speech_input
from lipsync_core.speech.boundaries import refine_stops
from lipsync_core.speech.phoneloop import phone_loop
from lipsync_core.speech.tts import STOPS
from lipsync_core.visemes import CMU_PHONEMES, VisemeSet, default_visemes

#: A pause or noise this short (s) right before a recognized stop is the stop's closure.
MAX_CLOSURE_GAP = 0.15


def recognize(samples: np.ndarray, sample_rate: int, visemes: VisemeSet | None = None,
              source: str = "audio", stops: bool = True) -> Alignment:
    """Phones recognized in ``samples`` (float, frames x channels or mono, any rate), each with
    its confidence (0-1), and the tags built from them (no words). Times in seconds."""
    visemes = visemes or default_visemes()
    x = speech_input(samples, sample_rate)
    duration = len(x) / 16000
    segs = [(p.name, p.start, p.frames, p.score) for p in phone_loop(x)]
    known = set(CMU_PHONEMES)
    phones: list[AlignedPhone] = []
    closure_from = None
    for k, (name, start, frames, gop) in enumerate(segs):
        a, b = start * FRAME, (start + frames) * FRAME
        if name not in known:  # SIL and the noise fillers: a pause
            nxt = segs[k + 1][0] if k + 1 < len(segs) else None
            if nxt in STOPS and b - a <= MAX_CLOSURE_GAP:
                closure_from = a  # the quiet before a stop is its closure: the stop starts here
            elif phones and phones[-1].phoneme == "SIL":
                phones[-1] = AlignedPhone("SIL", phones[-1].start, b, None)
            elif b - a >= MIN_SILENCE or not phones:
                phones.append(AlignedPhone("SIL", a, b, None))
            else:  # a short filler: the phone before it goes on
                p = phones[-1]
                phones[-1] = AlignedPhone(p.phoneme, p.start, b, None, p.confidence, p.gop)
            continue
        if closure_from is not None:
            a, closure_from = closure_from, None
        conf = round(float(np.exp(min(gop, 0.0) / GOP_SCALE)), 4)
        phones.append(AlignedPhone(name, a, b, None, conf, gop))
    if stops:
        phones = refine_stops(phones, x, 16000)
    return Alignment(phones, tags_from_phones(phones, duration, visemes, source), [], {},
                     [p.confidence for p in phones if p.confidence is not None])


def recognize_file(audio_path: str | Path, visemes: VisemeSet | None = None) -> Alignment:
    """`recognize` on an audio file (WAV, FLAC, OGG, ...)."""
    data, sr = read_audio(audio_path)
    return recognize(data, sr, visemes, source=str(audio_path))
