"""Forced alignment of a transcript to a recording with pocketsphinx 5 (en-us model, CMU dict).

Two passes, as pocketsphinx requires: a word-level alignment (`set_align_text`), whose words are
checked against the transcript, then the phone-level one (`set_alignment`, `get_alignment`).
Words missing from the dictionary get espeak-ng's pronunciation mapped to ARPAbet (listed in the
result's ``oov`` so callers can warn); a user dictionary overrides both. Recordings of several
minutes align in one pass (4 minutes of speech take about 15 s here).
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.speech.audio import read_audio, to_int16, to_mono
from lipsync_core.speech.boundaries import refine_stops
from lipsync_core.speech.espeak import text_to_phonemes
from lipsync_core.speech.normalize import Token, bare_word, normalize
from lipsync_core.speech.phonemes import espeak_to_arpabet
from lipsync_core.tags import MIN_GAP, TagTrack, build_track
from lipsync_core.visemes import CMU_PHONEMES, VisemeSet, default_visemes

FRAME = 0.01  # s, pocketsphinx's frame shift
#: Silences at least this long (s) become sil tags.
MIN_SILENCE = 0.08
#: Beam settings tried in turn: pocketsphinx's defaults prune correct paths on some utterances.
BEAMS = ({"beam": 1e-120, "wbeam": 1e-100, "pbeam": 1e-120},
         {"beam": 1e-200, "wbeam": 1e-160, "pbeam": 1e-200})
_FILLERS = {"<sil>", "<s>", "</s>", "[NOISE]", "sil"}
#: A transcript that does not match squeezes many phones to the HMM's 3-frame minimum; correct
#: ones stay under ~20% on our test set (wrong ones over 45%).
MAX_MIN_DURATION_SHARE = 0.35
#: Untranscribed speech: a run of at least this many seconds of 10 ms frames, inside an aligned
#: silence, each louder than this fraction of the median speech phone's RMS. A stop's burst or
#: a nasal's murmur at a silence's edge is far shorter.
LOUD_SILENCE = (0.15, 0.35)
#: pocketsphinx's probabilities of a silence and of a filler between words (``silprob``,
#: ``fillprob``): its defaults, then those of the alignments tried in turn when an aligned pause
#: holds at least `RETRY_LOUD_RUN` s of speech (real pauses survive even the last: their frames
#: fit no phone). Lowering them for every line costs the Festival voices 1-3 ms of onset error
#: (measured), so they are a retry.
PAUSE_PROBS = ((0.005, 1e-8), (1e-6, 1e-8), (1e-10, 1e-10), (1e-20, 1e-20))
RETRY_LOUD_RUN = 0.08


@dataclass(frozen=True)
class AlignedPhone:
    phoneme: str
    start: float  # s
    end: float    # s
    word: str | None


@dataclass
class Alignment:
    """Phones with times (s), the tags built from them, and the words that needed a
    pronunciation from espeak-ng (``oov``: word -> ARPAbet)."""

    phones: list[AlignedPhone]
    tags: TagTrack
    words: list[tuple[str, float, float]]
    oov: dict[str, str] = field(default_factory=dict)


def parse_dictionary(text: str, source: str = "dictionary") -> dict[str, str]:
    """A CMU-format pronunciation dictionary: ``word PH PH ...`` per line (``;;;`` comments,
    ``word(2)`` variants). Phonemes are ARPAbet with optional stress digits."""
    out: dict[str, str] = {}
    valid = set(CMU_PHONEMES)
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#")[0].strip()
        if not line or line.startswith(";;;"):
            continue
        parts = line.split()
        if len(parts) < 2:
            raise InputError("expected a word and its phonemes", source, f"line {n}")
        word = re.sub(r"\(\d+\)$", "", parts[0]).lower()
        phones = [p.upper().rstrip("012") for p in parts[1:]]
        bad = [p for p in phones if p not in valid]
        if bad:
            raise InputError(f"unknown ARPAbet phoneme(s) {' '.join(bad)} for {word!r}", source,
                             f"line {n}")
        out.setdefault(word, " ".join(phones))
    return out


@lru_cache(maxsize=4096)
def espeak_pronunciation(word: str) -> str:
    """ARPAbet pronunciation of ``word`` from espeak-ng's letter-to-sound rules."""
    phones = [p for m in text_to_phonemes(word) for p in (espeak_to_arpabet(m) or []) if p != "SIL"]
    return " ".join(phones)


class _Aligner:
    """One pocketsphinx decoder per setting (beam index, `PAUSE_PROBS`), created on first
    use (loading takes ~0.3 s), and the words this module added to each (pocketsphinx can add
    words but not remove them)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.decoders: dict[tuple[int, float, float], object] = {}
        self.added: dict[tuple[int, float, float], dict[str, str]] = {}

    def decoder(self, key: tuple[int, float, float], fresh: bool = False):
        if fresh or key not in self.decoders:
            import pocketsphinx

            self.decoders[key] = pocketsphinx.Decoder(lm=None, bestpath=False, loglevel="FATAL",
                                                      silprob=key[1], fillprob=key[2],
                                                      **BEAMS[key[0]])
            self.added[key] = {}
        return self.decoders[key], self.added[key]


_ALIGNER = _Aligner()


def _run(dec, pcm: bytes, words: list[str]):
    """Word pass, check, phone pass. Returns the phone alignment or None when it fails."""
    dec.set_align_text(" ".join(words))
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    if dec.hyp() is None:
        return None, None
    got = [re.sub(r"\(\d+\)$", "", s.word) for s in dec.seg() if s.word not in _FILLERS]
    if got != words:
        return None, got
    dec.set_alignment()
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    # Never hyp() from here on: it crashes pocketsphinx after set_alignment.
    return dec.get_alignment(), got


def _add_alternative(dec, word: str, pron: str) -> None:
    """Add ``pron`` as the next alternative ``word(k)`` of a dictionary word, unless it is one
    already; the aligner then picks the variant that fits (a CMU entry cannot be replaced)."""
    k = 1
    while (have := dec.lookup_word(word if k == 1 else f"{word}({k})")) is not None:
        if have.split() == pron.split():
            return
        k += 1
    dec.add_word(f"{word}({k})", pron, True)


def align(samples: np.ndarray, sample_rate: int, text: str, dictionary: dict[str, str] | None = None,
          visemes: VisemeSet | None = None, source: str = "audio", stops: bool = True) -> Alignment:
    """Align ``text`` to audio ``samples`` (float, frames x channels or mono, any rate).

    With ``stops`` (the default) each stop's onset is moved to the start of its closure where the
    audio shows one (`lipsync_core.speech.boundaries`).

    Raises `InputError` (naming ``source``) when the transcript has no words, the alignment fails,
    or the aligned words differ from the transcript: never returns partial tags.
    """
    visemes = visemes or default_visemes()
    tokens = normalize(text)
    if not tokens:
        raise InputError("the transcript has no words to align", "--text")
    x = to_mono(samples, sample_rate, 16000)
    duration = len(x) / 16000
    pcm = to_int16(x).tobytes()
    owner: list[Token] = [t for t in tokens for _ in t.words]
    words = [w for t in tokens for w in t.words]
    dictionary = dictionary or {}

    aligned, oov = _align_words(pcm, words, dictionary, PAUSE_PROBS[0], source, duration)
    phones, word_times = _phones(aligned, owner)
    for probs in PAUSE_PROBS[1:]:
        if _loud_silence(phones, x)[1] < RETRY_LOUD_RUN:
            break
        # the aligner parked speech in a pause and squeezed the words after it: align again with
        # pauses made less likely, and keep that when it leaves no speech in a silence
        try:
            again = _phones(_align_words(pcm, words, dictionary, probs, source, duration)[0], owner)
        except InputError:
            continue
        if _loud_silence(again[0], x)[1] < RETRY_LOUD_RUN:
            phones, word_times = again
    _check_plausible(phones, x, source)
    if stops:
        phones = refine_stops(phones, x, 16000)
    return Alignment(phones, tags_from_phones(phones, duration, visemes, source), word_times, oov)


def _align_words(pcm: bytes, words: list[str], dictionary: dict[str, str],
                 probs: tuple[float, float], source: str, duration: float):
    """pocketsphinx's alignment of ``words`` to ``pcm`` as (word, start frame, frames, phones)
    tuples, and the words that took espeak-ng's pronunciation; the wider beam is tried when the
    first fails. Raises `InputError` when neither aligns the transcript."""
    with _ALIGNER.lock:
        oov: dict[str, str] = {}
        result, got = None, None
        for i in range(len(BEAMS)):
            dec, added = _ALIGNER.decoder((i, *probs))
            desired = {}
            for w in dict.fromkeys(words):
                if w in dictionary:
                    desired[w] = dictionary[w]
                elif w in added or dec.lookup_word(w) is None:
                    desired[w] = espeak_pronunciation(w)
            if any(w in added and added[w] != p for w, p in desired.items()):
                dec, added = _ALIGNER.decoder((i, *probs), fresh=True)
            for w, pron in desired.items():
                if not pron:
                    raise InputError(f"no pronunciation for {w!r} (add it with --dict)", "--text")
                if w not in dictionary:
                    oov[w] = pron
                if w in added:
                    continue
                if dec.lookup_word(w) is None:
                    dec.add_word(w, pron, True)
                    added[w] = pron
                else:
                    _add_alternative(dec, w, pron)
            result, got = _run(dec, pcm, words)
            if result is not None:
                break
        if result is None:
            if got:
                raise InputError(f"aligned words differ from the transcript: got {' '.join(got)!r}, "
                                 f"expected {' '.join(words)!r}", source)
            raise InputError(f"alignment failed: the transcript ({len(words)} words) could not be "
                             f"matched to {duration:.2f} s of audio (wrong transcript or audio?)",
                             source)
        return ([(w.name, w.start, w.duration, [(p.name, p.start, p.duration) for p in w])
                 for w in result], oov)


def _phones(aligned: list, owner: list[Token]):
    """Phones (silences of at least `MIN_SILENCE` as SIL) and (word, start, end) times, in
    seconds, from `_align_words`'s tuples; words are labelled with their transcript tokens."""
    phones: list[AlignedPhone] = []
    word_times: list[tuple[str, float, float]] = []
    k = 0
    for name, start, dur, ph in aligned:
        if name in _FILLERS or not ph:
            if dur * FRAME >= MIN_SILENCE:
                phones.append(AlignedPhone("SIL", start * FRAME, (start + dur) * FRAME, None))
            continue
        token = bare_word(owner[k].text) or owner[k].text
        k += 1
        word_times.append((token, start * FRAME, (start + dur) * FRAME))
        for pname, pstart, pdur in ph:
            if pname == "SIL":
                continue
            phones.append(AlignedPhone(pname, pstart * FRAME, (pstart + pdur) * FRAME, token))
    return phones, word_times


def _rms(x: np.ndarray, a: float, b: float) -> float:
    seg = x[int(a * 16000):int(b * 16000)]
    return float(np.sqrt(np.mean(seg * seg))) if seg.size else 0.0


def _loud_silence(phones: list[AlignedPhone], x: np.ndarray) -> tuple[AlignedPhone | None, float]:
    """The aligned silence holding the longest run of speech-loud 10 ms frames (louder than
    ``LOUD_SILENCE[1]`` of the median speech phone's RMS), and that run in seconds."""
    speech = [p for p in phones if p.phoneme != "SIL"]
    level = np.median([_rms(x, p.start, p.end) for p in speech]) if speech else 0.0
    worst: tuple[AlignedPhone | None, float] = (None, 0.0)
    for p in phones:
        if p.phoneme != "SIL":
            continue
        seg = x[int(p.start * 16000):int(p.end * 16000)]
        frames = seg[: len(seg) // 160 * 160].reshape(-1, 160)
        loud = np.sqrt((frames * frames).mean(axis=1)) > LOUD_SILENCE[1] * level
        run = best = 0
        for flag in loud:
            run = run + 1 if flag else 0
            best = max(best, run)
        if best * FRAME > worst[1]:
            worst = (p, best * FRAME)
    return worst


def _check_plausible(phones: list[AlignedPhone], x: np.ndarray, source: str) -> None:
    """Forced alignment always 'succeeds' when the search reaches the end; reject the two ways a
    mismatched transcript shows: phones squeezed to the minimum, or speech left in a silence."""
    speech = [p for p in phones if p.phoneme != "SIL"]
    short = sum(1 for p in speech if p.end - p.start <= 3 * FRAME + 1e-9)
    if len(speech) >= 8 and short / len(speech) > MAX_MIN_DURATION_SHARE:
        raise InputError(f"alignment is implausible: {short} of {len(speech)} phones squeezed to the "
                         "30 ms minimum (does the transcript match the audio?)", source)
    p, run = _loud_silence(phones, x)
    if p is not None and run >= LOUD_SILENCE[0]:
        raise InputError(f"speech at {p.start:.2f}-{p.end:.2f} s is not in the transcript "
                         "(it aligned as silence)", source)


def tags_from_phones(phones: list, duration: float, visemes: VisemeSet | None = None,
                     source: str = "alignment") -> TagTrack:
    """Tags from timed phones (objects with phoneme, start, end, word): a sil tag at 0 when the
    speech starts later, phones shorter than 1 ms merged into their neighbour."""
    entries: list[dict] = []
    if not phones or phones[0].start >= MIN_GAP:
        entries.append({"time": 0.0, "viseme": "sil", "phoneme": "SIL",
                        "end": round(phones[0].start if phones else duration, 6)})
    for p in phones:
        t = round(p.start, 6)
        if entries and t - entries[-1]["time"] < MIN_GAP:
            continue
        e = {"time": t, "phoneme": p.phoneme, "end": round(p.end, 6)}
        if p.phoneme == "SIL":
            e["viseme"] = "sil"
        if p.word:
            e["word"] = p.word
        entries.append(e)
    return build_track(entries, max(duration, entries[-1]["end"]), visemes, source=source)


def align_file(audio_path: str | Path, text: str, dictionary: dict[str, str] | None = None,
               visemes: VisemeSet | None = None) -> Alignment:
    """`align` on an audio file (WAV, FLAC, OGG, ...)."""
    data, sr = read_audio(audio_path)
    return align(data, sr, text, dictionary, visemes, source=str(audio_path))
