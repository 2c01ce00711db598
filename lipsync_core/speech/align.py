"""Forced alignment of a transcript to a recording with pocketsphinx 5 (en-us model, CMU dict).

Two passes, as pocketsphinx requires: a word-level alignment (`set_align_text`), whose words are
checked against the transcript, then the phone-level one (`set_alignment`, `get_alignment`).
Words missing from the dictionary get espeak-ng's pronunciation mapped to ARPAbet (listed in the
result's ``oov`` so callers can warn); a user dictionary overrides both. Recordings of several
minutes align in one pass (4 minutes of speech take about 15 s here).
"""

from __future__ import annotations

import re
import statistics
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.speech.audio import read_audio, to_int16, to_mono
from lipsync_core.speech.boundaries import refine_stops
from lipsync_core.speech.espeak import text_to_phonemes
from lipsync_core.speech.normalize import Token, bare_word, normalize
from lipsync_core.speech.phoneloop import (
    LoopPhone,
    PendingLoop,
    frame_scores,
    llr,
    phone_loop,
    speech_spanned,
    start_phone_loop,
)
from lipsync_core.speech.phonemes import espeak_to_arpabet
from lipsync_core.speech.sphinx import new_decoder
from lipsync_core.tags import MIN_GAP, TagTrack, build_track
from lipsync_core.visemes import CMU_PHONEMES, VisemeSet, default_visemes

FRAME = 0.01  # s, pocketsphinx's frame shift
#: Silences at least this long (s) become sil tags.
MIN_SILENCE = 0.08
#: Beam settings tried in turn: pocketsphinx's defaults prune correct paths on some utterances.
BEAMS = ({"beam": 1e-120, "wbeam": 1e-100, "pbeam": 1e-120},
         {"beam": 1e-200, "wbeam": 1e-160, "pbeam": 1e-200})
_FILLERS = {"<sil>", "<s>", "</s>", "[NOISE]", "sil"}
#: A 10 ms frame is speech-loud above this fraction of the median speech phone's RMS (the retry's
#: test for speech parked in a pause).
LOUD_RATIO = 0.35
#: pocketsphinx's probabilities of a silence and of a filler between words (``silprob``,
#: ``fillprob``): its defaults, then those of the alignments tried in turn when an aligned pause
#: holds at least `RETRY_LOUD_RUN` s of speech (real pauses survive even the last: their frames
#: fit no phone). Lowering them for every line costs the Festival voices 1-3 ms of onset error
#: (measured), so they are a retry.
PAUSE_PROBS = ((0.005, 1e-8), (1e-6, 1e-8), (1e-10, 1e-10), (1e-20, 1e-20))
RETRY_LOUD_RUN = 0.08
#: A quiet pause at least this long (s) must survive a retry.
KEEP_PAUSE = 0.25


#: Goodness of pronunciation (GOP) of a stretch of the alignment: its acoustic score per 10 ms
#: frame (units: pocketsphinx's scaled log, base 1.0001 shifted 10 bits). pocketsphinx scores a
#: frame against the best senone it computed for it, and an alignment computes only its own
#: states' senones, so this is relative to the transcript's neighbourhood (0 = the aligned state
#: is the best of those), not to what the audio best matches: that reference is the free phone
#: decode the `against_loop` checks use. A word's confidence is exp(GOP / GOP_SCALE), in (0, 1].
GOP_SCALE = 50.0
#: A transcript whose words' mean confidence (geometric: exp(mean GOP / GOP_SCALE)) is under
#: this does not fit the audio (``--min-confidence``).
MIN_CONFIDENCE = 0.4
#: A word whose GOP is this far under the recording's median word is not in the audio: the
#: reference is the recording itself, so a noisy room or a synthetic voice that the acoustic model
#: fits less well lowers every word alike and trips nothing. The margin grows by WORD_DROP[1] per
#: tenfold of words past ten, since a long recording's worst word is worse by chance alone.
WORD_DROP = (60.0, 10.0)
#: A phone of at least LONG_PHONE[0] s that fits worse than LONG_PHONE[1], in the last word or a
#: word before a pause (where missing words are absorbed), has absorbed words the transcript is
#: missing (a long phone that fits, a drawn-out final fricative or a held vowel, is speech; and
#: inside a long recording a stray one is more likely an alignment slip than a missing word).
LONG_PHONE = (0.3, -55.0)
#: The longest a phone of each manner lasts in speech the transcript matches (s, as the aligner
#: segments it): held longer, and fitting less than well (GOP under HELD_GOP), it has absorbed
#: words the transcript lacks, anywhere in the line. On the ROC's right transcripts the longest
#: were a stop 0.31 s (its closure included, which the check does not even count), a nasal or
#: approximant 0.30, a fricative 0.58, a vowel 0.68 (phrase-final lengthening); the limits leave
#: 0.1 s above those. A drawn-out vowel that fits ("nooo") passes.
#: HH (aspiration, at most 0.22 s there) is held to 0.4 s whatever its fit: its model fits any
#: breathy frame, and a wrong transcript's HH took 0.5-1.1 s of other words at a GOP of -1.
HELD_PHONE = {"stop": 0.4, "sonorant": 0.45, "fricative": 0.7, "vowel": 0.8, "aspiration": 0.4}
HELD_GOP = -30.0
_MANNER = {**dict.fromkeys(("P", "B", "T", "D", "K", "G", "CH", "JH"), "stop"),
           **dict.fromkeys(("M", "N", "NG", "L", "R", "W", "Y"), "sonorant"),
           **dict.fromkeys(("F", "V", "S", "Z", "SH", "ZH", "TH", "DH"), "fricative"),
           "HH": "aspiration",
           **dict.fromkeys(("AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW",
                            "OY", "UH", "UW"), "vowel")}
#: A pause that still holds this long a run (s) of frames as loud as the words, after the
#: retries (`PAUSE_PROBS`) could not free it, holds speech the transcript lacks: the silence
#: model takes missing words at a good fit under noise, so the fit alone misses them. On the
#: ROC's right transcripts the longest such run was 0.21 s (a natural recording at 10 dB SNR).
SPEECH_IN_PAUSE = 0.3
#: A pause of at least PAUSE[0] s that fits silence worse than PAUSE[1], or worse than the
#: recording's median word by PAUSE[2], holds speech the transcript does not have.
PAUSE = (0.15, -40.0, 30.0)
#: Against the free phone decode of the same audio (`lipsync_core.speech.phoneloop`): a
#: transcript whose phones fit, on average, worse than LOOP_FIT per frame than the decode's does
#: not fit the audio (the right transcripts' lowest over the ROC's cases and held-out sentences:
#: -31; the wrong ones that the confidence rules let through reach -74), and a phone spanning at
#: least ABSORBED[0] of the decode's speech phones while fitting worse than ABSORBED[1] has
#: absorbed words the transcript lacks (right transcripts' most: 4, where a long vowel or a
#: fricative is heard as a few; a truncated line's last phone spans 5-8).
LOOP_FIT = -35.0
ABSORBED = (5, -25.0)
#: The values above come from `benchmarks/alignment.py --roc` (docs/speech.md): right, wrong,
#: truncated and extra-word transcripts over 7 voices (natural recordings among them) and 6
#: conditions.


@dataclass(frozen=True)
class AlignedPhone:
    phoneme: str
    start: float  # s
    end: float    # s
    word: str | None
    confidence: float | None = None  # the word's (0-1)
    gop: float | None = None         # this phone's (a pause's too)
    word_index: int | None = None    # which word of the transcript


@dataclass
class Alignment:
    """Phones with times (s), the tags built from them, the words with their times and
    confidence (0-1), the words that needed a pronunciation from espeak-ng (``oov``: word ->
    ARPAbet), and, with ``force``, what the checks would have refused (``flagged``)."""

    phones: list[AlignedPhone]
    tags: TagTrack
    words: list[tuple[str, float, float]]
    oov: dict[str, str] = field(default_factory=dict)
    confidence: list[float] = field(default_factory=list)
    flagged: list[str] = field(default_factory=list)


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


@lru_cache(maxsize=1)
def _cmu_text() -> str:
    """The CMU dictionary pocketsphinx ships (130k words), as text."""
    import os

    import pocketsphinx

    path = os.path.join(os.path.dirname(pocketsphinx.__file__), "model", "en-us", "cmudict-en-us.dict")
    return Path(path).read_text(encoding="utf-8")


def _head(text: str, at: int) -> tuple[str, int, int]:
    """The word (without its ``(2)`` variant mark) of the line holding offset ``at``, and that
    line's start and end offsets."""
    start = text.rfind("\n", 0, at) + 1
    end = text.find("\n", start)
    end = len(text) if end < 0 else end
    line = text[start:end]
    return line.split(" ", 1)[0].split("(", 1)[0], start, end


def cmu_lines(text: str, word: str) -> list[str]:
    """Every line of the CMU dictionary ``text`` for ``word`` (its variants too), found by
    bisection: the dictionary is sorted by word (a test holds pocketsphinx's copy to that), so
    a word costs ~20 line reads where a scan of all 130k lines cost ~50 ms a transcript."""
    lo, hi = 0, len(text)
    while lo < hi:  # the first line whose word is >= word
        mid = (lo + hi) // 2
        head, start, end = _head(text, mid)
        if head < word:
            lo = end + 1
        else:
            hi = start
    out = []
    while lo < len(text):
        head, start, end = _head(text, lo)
        if head != word:
            break
        out.append(text[start:end])
        lo = end + 1
    return out


def _dictionary(words: list[str], user: dict[str, str]) -> tuple[str, dict[str, str]]:
    """A pronunciation dictionary for just ``words`` (CMU format) and the words that took
    espeak-ng's pronunciation. The CMU dictionary's lines for them (every variant) are found by
    bisection (`cmu_lines`, where pocketsphinx takes ~150 ms to load all 130k words); a user
    entry for a word the CMU dictionary has becomes one more variant the aligner may pick."""
    wanted = sorted(set(words))
    lines, have = [], {}
    text = _cmu_text()
    for w in wanted:
        for line in cmu_lines(text, w):
            have.setdefault(w, []).append(line.split(" ", 1)[1].split())
            lines.append(line)
    oov: dict[str, str] = {}
    for w in wanted:
        if w in user:
            pron = user[w]
        elif w in have:
            continue
        else:
            pron = oov[w] = espeak_pronunciation(w)
        if not pron:
            raise InputError(f"no pronunciation for {w!r} (add it with --dict)", "--text")
        if pron.split() in have.get(w, []):
            continue
        k = len(have.get(w, []))
        lines.append(f"{w}({k + 1}) {pron}" if k else f"{w} {pron}")
    return "\n".join(lines) + "\n", oov


def _decoder(dictionary_text: str, beam: int, probs: tuple[float, float]):
    """The aligner's decoder for one beam setting and pause probabilities."""
    return new_decoder(dictionary_text, lm=None, bestpath=False, silprob=probs[0], fillprob=probs[1],
                       **BEAMS[beam])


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


def align(samples: np.ndarray, sample_rate: int, text: str, dictionary: dict[str, str] | None = None,
          visemes: VisemeSet | None = None, source: str = "audio", stops: bool = True,
          min_confidence: float = MIN_CONFIDENCE, force: bool = False) -> Alignment:
    """Align ``text`` to audio ``samples`` (float, frames x channels or mono, any rate).

    With ``stops`` (the default) each stop's onset is moved to the start of its closure where the
    audio shows one (`lipsync_core.speech.boundaries`). Every word gets a confidence (0-1, see
    `GOP_SCALE`), carried by its tags.

    Raises `InputError` (naming ``source``) when the transcript has no words, the alignment fails,
    the aligned words differ from the transcript, or `findings` lists something (the words' mean
    confidence under ``min_confidence``, a word far under the others, a long phone that does not
    fit, a pause that holds speech, phones a free phone decode explains far better): never
    returns partial tags. With ``force`` the findings are listed in ``flagged`` instead.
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

    pending = start_phone_loop(x)
    try:
        phones, word_times, oov, problems = _aligned(pcm, x, words, owner, dictionary, source,
                                                     duration, min_confidence, pending)
    finally:
        pending.cancel()
    if problems and not force:
        raise InputError("; ".join(problems) + " (is the transcript right? --force keeps the "
                         "alignment, flagged)", source)
    if stops:
        phones = refine_stops(phones, x, 16000)
    by_word = {p.word_index: p.confidence for p in phones if p.word_index is not None}
    confidence = [by_word[i] for i in range(len(word_times))]
    return Alignment(phones, tags_from_phones(phones, duration, visemes, source), word_times, oov,
                     confidence, problems)


def _aligned(pcm: bytes, x: np.ndarray, words: list[str], owner: list[Token],
             dictionary: dict[str, str], source: str, duration: float, min_confidence: float,
             pending: PendingLoop):
    """`align`'s search: the phones, word times, words that took espeak-ng's pronunciation, and
    the checks' findings."""
    aligned, oov = _align_words(pcm, words, dictionary, PAUSE_PROBS[0], source, duration)
    phones, word_times = _phones(aligned, owner)
    for probs in PAUSE_PROBS[1:]:
        if _loud_silence(phones, x)[1] < RETRY_LOUD_RUN:
            break
        # the aligner may have parked speech in a pause (its beam pruned the right path) and
        # squeezed the words after it: align again with pauses made less likely, and keep that
        # when it leaves no speech in a pause and keeps every quiet pause of the first
        try:
            again = _phones(_align_words(pcm, words, dictionary, probs, source, duration)[0], owner)
        except InputError:
            continue
        if _loud_silence(again[0], x)[1] < RETRY_LOUD_RUN and _keeps_pauses(phones, again[0], x):
            phones, word_times = again
    return phones, word_times, oov, findings(phones, x, min_confidence, pending())


def _align_words(pcm: bytes, words: list[str], dictionary: dict[str, str],
                 probs: tuple[float, float], source: str, duration: float):
    """pocketsphinx's alignment of ``words`` to ``pcm`` as (word, start frame, frames, score,
    phones) tuples (phones as (name, start, frames, score)), and the words that took espeak-ng's
    pronunciation; the wider beam is tried when the first fails. Raises `InputError` when
    neither aligns the transcript."""
    text, oov = _dictionary(words, dictionary)
    result, got = None, None
    for i in range(len(BEAMS)):
        result, got = _run(_decoder(text, i, probs), pcm, words)
        if result is not None:
            break
    if result is None:
        if got:
            raise InputError(f"aligned words differ from the transcript: got {' '.join(got)!r}, "
                             f"expected {' '.join(words)!r}", source)
        raise InputError(f"alignment failed: the transcript ({len(words)} words) could not be "
                         f"matched to {duration:.2f} s of audio (wrong transcript or audio?)", source)
    return ([(w.name, w.start, w.duration, w.score,
              [(p.name, p.start, p.duration, p.score) for p in w]) for w in result], oov)


def _phones(aligned: list, owner: list[Token]):
    """Phones (silences of at least `MIN_SILENCE` as SIL) with their GOP and their word's
    confidence, and (word, start, end) times, in seconds, from `_align_words`'s tuples; words are
    labelled with their transcript tokens."""
    phones: list[AlignedPhone] = []
    word_times: list[tuple[str, float, float]] = []
    k = 0
    for name, start, dur, score, ph in aligned:
        if name in _FILLERS or not ph:
            if dur * FRAME >= MIN_SILENCE:
                phones.append(AlignedPhone("SIL", start * FRAME, (start + dur) * FRAME, None,
                                           gop=score / max(dur, 1)))
            continue
        token = bare_word(owner[k].text) or owner[k].text
        k += 1
        word_times.append((token, start * FRAME, (start + dur) * FRAME))
        conf = round(float(np.exp(min(score / max(dur, 1), 0.0) / GOP_SCALE)), 4)
        for pname, pstart, pdur, pscore in ph:
            if pname == "SIL":
                continue
            phones.append(AlignedPhone(pname, pstart * FRAME, (pstart + pdur) * FRAME, token, conf,
                                       pscore / max(pdur, 1), k - 1))
    return phones, word_times


def implausible(phones: list[AlignedPhone], min_confidence: float = MIN_CONFIDENCE) -> list[str]:
    """What in an alignment the audio does not support, one line each (times in s): a transcript
    whose words' mean confidence is under ``min_confidence``, words far under the recording's own
    level (`WORD_DROP`), long phones that do not fit (`LONG_PHONE`, and any phone held longer
    than its manner allows, `HELD_PHONE`: words were absorbed), and pauses whose frames are
    speech (`PAUSE`)."""
    out = []
    words: dict[int, list[AlignedPhone]] = {}
    for p in phones:
        if p.word_index is not None:
            words.setdefault(p.word_index, []).append(p)
    if not words:
        return out
    gop = {i: GOP_SCALE * float(np.log(max(ps[0].confidence or 1e-9, 1e-9))) for i, ps in words.items()}
    median = statistics.median(gop.values())
    mean_conf = float(np.exp(np.mean(list(gop.values())) / GOP_SCALE))

    def named(ids):
        return ", ".join(f"{words[i][0].word!r} {words[i][0].start:.2f}-{words[i][-1].end:.2f} s "
                         f"({words[i][0].confidence:.2f})" for i in ids)
    if mean_conf < min_confidence:
        worst = sorted(gop, key=gop.get)[:5]
        out.append(f"the transcript does not fit the audio: its words' mean confidence is "
                   f"{mean_conf:.2f} (< {min_confidence:g}); least supported: {named(sorted(worst))}")
    margin = WORD_DROP[0] + WORD_DROP[1] * float(np.log10(max(len(gop), 10) / 10))
    dropped = [i for i, g in gop.items() if g < median - margin]
    if dropped:
        out.append(f"words the audio does not have (far under the recording's other words): "
                   f"{named(dropped)}")
    last = max(words)
    before_pause = {phones[k].word_index for k in range(len(phones) - 1)
                    if phones[k + 1].phoneme == "SIL" and phones[k].word_index is not None}
    for p in phones:
        held = p.end - p.start
        manner = _MANNER.get(p.phoneme)
        if p.phoneme != "SIL" and p.gop is not None and (
                (held >= LONG_PHONE[0] and p.gop < LONG_PHONE[1]
                 and (p.word_index == last or p.word_index in before_pause))
                or (manner is not None and held > HELD_PHONE[manner]
                    and (p.gop < HELD_GOP or manner == "aspiration"))):
            out.append(f"{p.phoneme} of {p.word!r} held {held:.2f} s at {p.start:.2f} s "
                       "(words missing from the transcript?)")
        elif (p.phoneme == "SIL" and p.end - p.start >= PAUSE[0] and p.gop is not None
              and (p.gop < PAUSE[1] or p.gop < median - PAUSE[2])):
            out.append(f"speech at {p.start:.2f}-{p.end:.2f} s is not in the transcript (it "
                       "aligned as a pause)")
    return out


def speech_in_pauses(phones: list[AlignedPhone], x: np.ndarray) -> list[str]:
    """The aligned pause holding a run of at least `SPEECH_IN_PAUSE` s of frames as loud as the
    words (``x``: the audio, 16 kHz mono), one line, or nothing."""
    pause, run = _loud_silence(phones, x)
    if pause is None or run < SPEECH_IN_PAUSE:
        return []
    return [f"speech at {pause.start:.2f}-{pause.end:.2f} s is not in the transcript ({run:.2f} s "
            "of it as loud as the words aligned as a pause)"]


def against_loop(phones: list[AlignedPhone], loop: list[LoopPhone]) -> list[str]:
    """What the free phone decode of the same audio (``loop``, `phoneloop.phone_loop`) says the
    alignment's ``phones`` miss, one line each (times in s): phones that fit far worse on average
    than the decode (`LOOP_FIT`), and single phones that hold several of its phones (`ABSORBED`)."""
    if not loop:
        return []
    scores = frame_scores(loop, max(p.start + p.frames for p in loop))
    rated = [(p, d) for p in phones if p.phoneme != "SIL" and p.gop is not None
             and (d := llr(p.gop, p.start, p.end, scores)) is not None]
    if not rated:
        return []
    out = []
    mean = float(np.mean([d for _, d in rated]))
    if mean < LOOP_FIT:
        out.append(f"the transcript does not fit the audio: its phones fit {-mean:.0f} per frame "
                   f"worse than a free phone decode of it (limit {-LOOP_FIT:g})")
    for p, d in rated:
        if d < ABSORBED[1] and (n := speech_spanned(loop, p.start, p.end)) >= ABSORBED[0]:
            out.append(f"{p.phoneme} of {p.word!r} at {p.start:.2f}-{p.end:.2f} s holds {n} phones "
                       "of a free decode that fit it better (words missing from the transcript?)")
    return out


def findings(phones: list[AlignedPhone], x: np.ndarray, min_confidence: float = MIN_CONFIDENCE,
             loop: list[LoopPhone] | None = None) -> list[str]:
    """Everything the checks find in an alignment (``x``: the audio, 16 kHz mono): `implausible`,
    `speech_in_pauses` and `against_loop` (``loop``: the free phone decode of ``x``, decoded here
    when not given, ~0.07 s per second of audio)."""
    return (implausible(phones, min_confidence) + speech_in_pauses(phones, x)
            + against_loop(phones, phone_loop(x) if loop is None else loop))


def _rms(x: np.ndarray, a: float, b: float) -> float:
    seg = x[int(a * 16000):int(b * 16000)]
    return float(np.sqrt(np.mean(seg * seg))) if seg.size else 0.0


def _keeps_pauses(before: list[AlignedPhone], after: list[AlignedPhone], x: np.ndarray) -> bool:
    """Whether every quiet pause of ``before`` (at least `KEEP_PAUSE` s, no speech-loud run of
    `RETRY_LOUD_RUN`) is still, at least half of it, a pause in ``after``: a retry may give up a
    short breath to free a parked word, not a pause between sentences."""
    sils = [(p.start, p.end) for p in after if p.phoneme == "SIL"]
    level = _speech_level(before, x)
    for p in before:
        if p.phoneme != "SIL" or p.end - p.start < KEEP_PAUSE or _loud_run(p, x, level) >= RETRY_LOUD_RUN:
            continue
        kept = sum(max(0.0, min(p.end, b) - max(p.start, a)) for a, b in sils)
        if kept < 0.5 * (p.end - p.start):
            return False
    return True


def _speech_level(phones: list[AlignedPhone], x: np.ndarray) -> float:
    """The median RMS of the speech phones."""
    speech = [p for p in phones if p.phoneme != "SIL"]
    # statistics, not numpy: np.median imports numpy.ma (~20 ms of a one-line command)
    return statistics.median(_rms(x, p.start, p.end) for p in speech) if speech else 0.0


def _loud_run(p: AlignedPhone, x: np.ndarray, level: float) -> float:
    """The longest run (s) of 10 ms frames in ``p`` louder than `LOUD_RATIO` of ``level``."""
    seg = x[int(p.start * 16000):int(p.end * 16000)]
    frames = seg[: len(seg) // 160 * 160].reshape(-1, 160)
    loud = np.sqrt((frames * frames).mean(axis=1)) > LOUD_RATIO * level
    run = best = 0
    for flag in loud:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best * FRAME


def _loud_silence(phones: list[AlignedPhone], x: np.ndarray) -> tuple[AlignedPhone | None, float]:
    """The aligned silence holding the longest run of speech-loud frames (`_loud_run`), and that
    run in seconds."""
    level = _speech_level(phones, x)
    worst: tuple[AlignedPhone | None, float] = (None, 0.0)
    for p in phones:
        if p.phoneme == "SIL" and (run := _loud_run(p, x, level)) > worst[1]:
            worst = (p, run)
    return worst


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
        if getattr(p, "confidence", None) is not None:
            e["confidence"] = p.confidence
        entries.append(e)
    return build_track(entries, max(duration, entries[-1]["end"]), visemes, source=source)


def align_file(audio_path: str | Path, text: str, dictionary: dict[str, str] | None = None,
               visemes: VisemeSet | None = None, min_confidence: float = MIN_CONFIDENCE,
               force: bool = False) -> Alignment:
    """`align` on an audio file (WAV, FLAC, OGG, ...)."""
    data, sr = read_audio(audio_path)
    return align(data, sr, text, dictionary, visemes, source=str(audio_path),
                 min_confidence=min_confidence, force=force)
