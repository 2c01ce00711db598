"""TTS with exact timing: espeak-ng's or Festival's audio and the phonemes it produced, as
`lipsync.tags`.

espeak-ng reports a stop consonant at its release; the closure silence before it (20-50 ms) is
part of the stop, and for P/B/M the lips are already shut there, so a stop's tag starts where
that silence starts (found in the audio, `closure_onset`). Festival reports every segment's
start and end from its own duration model, a stop's closure included, so its times are taken as
they are.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.speech import festival
from lipsync_core.speech.audio import resample
from lipsync_core.speech.espeak import synthesize
from lipsync_core.speech.normalize import bare_word
from lipsync_core.speech.phonemes import espeak_split, espeak_to_arpabet, ipa_visemes
from lipsync_core.tags import MIN_GAP, TagTrack, build_track
from lipsync_core.visemes import VisemeSet, default_visemes

#: Phonemes whose onset is a closure: oral stops and affricates.
STOPS = frozenset("P B T D K G CH JH".split())
#: Longest closure searched for before a stop's release (s).
MAX_CLOSURE = 0.08
#: A frame is closure silence below this fraction of the utterance's loud-frame RMS.
SILENCE_RATIO = 0.06
_FRAME = 0.005  # s


@dataclass(frozen=True)
class Phone:
    """A phone with its onset and end (s) and the transcript word it belongs to: ARPAbet for
    English; for another language its IPA, with the viseme `ipa_visemes` gives it."""

    phoneme: str
    start: float
    end: float
    word: str | None
    viseme: str | None = None


@dataclass
class Speech:
    """Synthesized speech: int16 mono audio at ``sample_rate``, its phones and its tags."""

    audio: np.ndarray
    sample_rate: int
    phones: list[Phone]
    tags: TagTrack
    unknown: list[str] = field(default_factory=list)  # espeak phonemes with no mapping


def _frame_rms(audio: np.ndarray, sr: int) -> np.ndarray:
    n = max(1, int(round(_FRAME * sr)))
    frames = len(audio) // n
    x = audio[: frames * n].astype(np.float64).reshape(frames, n)
    return np.sqrt((x * x).mean(axis=1))


def closure_onset(rms: np.ndarray, sr_frames: float, release: float, floor: float,
                  earliest: float) -> float:
    """Start (s) of the low-energy run that ends at a stop's ``release`` (s): frames of ``rms``
    (one per 1 / ``sr_frames`` s) below ``floor``, at most `MAX_CLOSURE` back and not before
    ``earliest``. The release itself when no silent frame precedes it."""
    k = int(release * sr_frames)  # the frame holding the release
    lo = max(int(np.ceil(earliest * sr_frames)), int((release - MAX_CLOSURE) * sr_frames), 0)
    j = k
    while j - 1 >= lo and j - 1 < len(rms) and rms[j - 1] < floor:
        j -= 1
    return release if j == k else j / sr_frames


def _token_spans(text: str) -> list[tuple[int, int, str]]:
    return [(m.start(), m.end(), bare_word(m.group())) for m in re.finditer(r"\S+", text)]


#: The engines `say` speaks with, and each one's default voice.
ENGINES = {"espeak": "en-us", "festival": "slt"}


def say(text: str, voice: str | None = None, rate: int = 160, pitch: int = 50,
        sample_rate: int = 16000, visemes: VisemeSet | None = None,
        engine: str = "espeak") -> Speech:
    """Speak ``text`` and return the audio (resampled to ``sample_rate`` Hz) and tags with the
    exact phoneme onsets and ends, each with its transcript word.

    ``engine`` "espeak" (espeak-ng; ``voice`` an espeak voice, ``rate`` words per minute,
    ``pitch`` 0-100) or "festival" (``voice`` slt, kal or an installed Festival voice; its own
    pace and pitch). Both are deterministic: the same call gives the same samples."""
    visemes = visemes or default_visemes()
    if engine not in ENGINES:
        raise InputError(f"unknown speech engine {engine!r} (expected one of {', '.join(ENGINES)})",
                         "--engine")
    voice = voice or ENGINES[engine]
    if engine == "festival":
        audio, sr, phones = _festival_phones(text, voice)
        unknown, source = [], f"festival {voice}"
    elif voice.lower().startswith("en"):
        audio, sr, phones, unknown = _espeak_phones(text, voice, rate, pitch)
        source = "espeak-ng"
    else:  # any other language: espeak's IPA through the language-independent table
        audio, sr, phones, unknown = _espeak_ipa_phones(text, voice, rate, pitch)
        source = f"espeak-ng {voice}"
    duration = len(audio) / sr
    entries = []
    if not phones or phones[0].start >= MIN_GAP:
        entries.append({"time": 0.0, "viseme": "sil", "phoneme": "SIL",
                        "end": phones[0].start if phones else duration})
    for p in phones:
        e = {"time": round(p.start, 6), "phoneme": p.phoneme, "end": round(p.end, 6)}
        if p.viseme:
            e["viseme"] = p.viseme
        if p.word:
            e["word"] = p.word
        entries.append(e)
    tags = build_track(entries, duration, visemes, source=source)
    if sample_rate != sr:
        audio = np.clip(np.round(resample(audio, sr, sample_rate)), -32768, 32767).astype(np.int16)
    return Speech(audio, sample_rate, phones, tags, unknown)


def _festival_phones(text: str, voice: str) -> tuple[np.ndarray, int, list[Phone]]:
    """Festival's int16 audio, its rate and its segments as phones. Its stop segments already
    start at the closure (the quiet run begins a median 5 ms (slt) and 10 ms (kal) after the
    segment's start on benchmarks/sentences.txt), so no closure rule applies; words are the
    transcript's tokens ("3rd", not Festival's "third")."""
    audio, sr, segments = festival.synthesize(text, voice)
    spans = _token_spans(text)
    phones = []
    for s in segments:
        if s.end - s.start < MIN_GAP:
            continue
        word = s.word
        if s.token is not None and s.token < len(spans):
            word = spans[s.token][2] or s.word
        phones.append(Phone(s.phoneme, s.start, s.end, None if s.phoneme == "SIL" else word))
    pcm = np.clip(np.round(audio * 32768.0), -32768, 32767).astype(np.int16)
    return pcm, sr, phones


#: IPA symbols whose onset is a closure (plosives; an affricate starts with one).
IPA_STOPS = frozenset("p b t d k g ɡ c ɟ q ɢ ʈ ɖ".split())
#: espeak's IPA events name a pause "": one at least this long (s) is a silence tag.
IPA_MIN_PAUSE = 0.08


def _espeak_ipa_phones(text: str, voice: str, rate: int, pitch: int
                       ) -> tuple[np.ndarray, int, list[Phone], list[str]]:
    """espeak-ng's audio for a voice of any language, its phonemes in IPA as phones with their
    visemes (`ipa_visemes`: a diphthong takes its first part's), stops from their closures as in
    English, and the IPA it produced that the table does not know (spoken as "aa")."""
    syn = synthesize(text, voice, rate, pitch, ipa=True)
    closure = _ClosureFinder(syn.audio, syn.sample_rate)
    word_at = _word_finder(text, syn.words)
    phones: list[Phone] = []
    unknown: list[str] = []
    for ev, start, end in _timed(syn):
        if end - start < MIN_GAP:
            continue
        if not ev.mnemonic.strip():
            if end - start >= IPA_MIN_PAUSE:
                phones.append(Phone("SIL", start, end, None, "sil"))
            continue
        try:
            segments = ipa_visemes(ev.mnemonic)
        except KeyError:
            unknown.append(ev.mnemonic)
            segments = [(ev.mnemonic, "aa")]
        if not segments:
            continue
        if segments[0][0][0] in IPA_STOPS:
            start = closure.start(phones, start)
        phones.append(Phone(ev.mnemonic, start, end, word_at(ev.sample), segments[0][1]))
    return syn.audio, syn.sample_rate, phones, unknown


def _timed(syn) -> list:
    """(event, start, end) in seconds for each phoneme event: it lasts until the next one."""
    sr, ev = syn.sample_rate, syn.phonemes
    ends = [e.sample / sr for e in ev[1:]] + [len(syn.audio) / sr]
    return [(e, e.sample / sr, end) for e, end in zip(ev, ends, strict=True)]


class _ClosureFinder:
    """Moves a stop's onset from espeak's release back to its closure (`closure_onset`) in one
    utterance's audio, and ends the phone before it there."""

    def __init__(self, audio: np.ndarray, sr: int):
        self.rms = _frame_rms(audio, sr)
        self.floor = SILENCE_RATIO * (np.percentile(self.rms, 90) if self.rms.size else 0.0)

    def start(self, phones: list[Phone], release: float) -> float:
        earliest = (phones[-1].start + MIN_GAP) if phones else 0.0
        start = closure_onset(self.rms, 1 / _FRAME, release, self.floor, earliest)
        if phones and phones[-1].end > start:
            phones[-1] = replace(phones[-1], end=start)
        return start


def _word_finder(text: str, events: list):
    """sample -> the transcript token whose espeak word event began last before it."""
    spans = _token_spans(text)
    words = sorted(events, key=lambda w: w.sample)

    def word_at(sample: int) -> str | None:
        best = None
        for w in words:
            if w.sample <= sample:
                best = w
            else:
                break
        if best is None:
            return None
        for a, b, tok in spans:
            if a <= best.start < b:
                return tok or None
        return None
    return word_at


def _espeak_phones(text: str, voice: str, rate: int, pitch: int
                   ) -> tuple[np.ndarray, int, list[Phone], list[str]]:
    """espeak-ng's int16 audio, its rate, its phonemes as phones (stops from their closures) and
    the mnemonics it produced that have no ARPAbet mapping."""
    syn = synthesize(text, voice, rate, pitch)
    closure = _ClosureFinder(syn.audio, syn.sample_rate)
    word_at = _word_finder(text, syn.words)
    phones: list[Phone] = []
    unknown: list[str] = []
    for ev, start, end in _timed(syn):
        arpa = espeak_to_arpabet(ev.mnemonic)
        if arpa is None:
            unknown.append(ev.mnemonic)
            arpa = ["AH"]
        if not arpa or end - start < MIN_GAP:
            continue
        word = None if arpa == ["SIL"] else word_at(ev.sample)
        if arpa[0] in STOPS:
            start = closure.start(phones, start)
        if len(arpa) == 2:
            cut = start + espeak_split() * (end - start)
            phones += [Phone(arpa[0], start, cut, word), Phone(arpa[1], cut, end, word)]
        else:
            phones.append(Phone(arpa[0], start, end, word))
    return syn.audio, syn.sample_rate, phones, unknown
