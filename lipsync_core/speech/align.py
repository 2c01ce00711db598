"""Forced alignment of a transcript to a recording with pocketsphinx 5 (en-us model, CMU dict).

Two passes, as pocketsphinx requires: a word-level alignment (`set_align_text`), whose words are
checked against the transcript, then the phone-level one (`set_alignment`, `get_alignment`).
Words missing from the dictionary get espeak-ng's pronunciation mapped to ARPAbet (listed in the
result's ``oov`` so callers can warn); a user dictionary overrides both. Recordings of several
minutes align in one pass (4 minutes of speech take about 15 s here).
"""

from __future__ import annotations

import re
from contextlib import suppress
from functools import lru_cache
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from lipsync_core.speech.alignment import AlignedPhone, Alignment
from lipsync_core.speech.audio import read_audio, speech_band, to_int16
from lipsync_core.speech.boundaries import refine_stops
from lipsync_core.speech.espeak import text_to_phonemes
from lipsync_core.speech.normalize import Token, bare_word, normalize
from lipsync_core.speech.phoneloop import PendingLoop, start_phone_loop
from lipsync_core.speech.phonemes import espeak_to_arpabet
from lipsync_core.speech.sphinx import FRAME, new_decoder
from lipsync_core.speech.transcript_checks import (
    GOP_SCALE,
    MIN_CONFIDENCE,
    findings,
    loud_run,
    loud_silence,
    passes_up_to,
    rate_words,
    speech_level,
)
from lipsync_core.speech.transcript_rules import LIMIT
from lipsync_core.tags import MIN_GAP, TagTrack, build_track
from lipsync_core.visemes import CMU_PHONEMES, VisemeSet, default_visemes

#: Silences at least this long (s) become sil tags.
MIN_SILENCE = 0.08
#: Beam settings tried in turn: pocketsphinx's defaults prune correct paths on some utterances.
BEAMS = ({"beam": 1e-120, "wbeam": 1e-100, "pbeam": 1e-120},
         {"beam": 1e-200, "wbeam": 1e-160, "pbeam": 1e-200})
_FILLERS = {"<sil>", "<s>", "</s>", "[NOISE]", "sil"}
#: pocketsphinx's probabilities of a silence and of a filler between words (``silprob``,
#: ``fillprob``): its defaults, then those of the alignments tried in turn when an aligned pause
#: holds at least `RETRY_LOUD_RUN` s of speech (real pauses survive even the last: their frames
#: fit no phone). Lowering them for every line costs the Festival voices 1-3 ms of onset error
#: (measured), so they are a retry.
PAUSE_PROBS = ((0.005, 1e-8), (1e-6, 1e-8), (1e-10, 1e-10), (1e-20, 1e-20))
RETRY_LOUD_RUN = 0.08
#: A quiet pause at least this long (s) must survive a retry.
KEEP_PAUSE = 0.25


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


def _decoder(dictionary_text: str, beam: int, probs: tuple[float, float], all_senones: bool = False):
    """The aligner's decoder for one beam setting and pause probabilities; with ``all_senones``
    it scores every senone of the model in each frame, not only the transcript's."""
    return new_decoder(dictionary_text, lm=None, bestpath=False, silprob=probs[0], fillprob=probs[1],
                       compallsen=all_senones, **BEAMS[beam])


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
          min_confidence: float = MIN_CONFIDENCE, force: bool = False,
          loop: PendingLoop | None = None) -> Alignment:
    """Align ``text`` to audio ``samples`` (float, frames x channels or mono, any rate).

    With ``stops`` (the default) each stop's onset is moved to the start of its closure where the
    audio shows one (`lipsync_core.speech.boundaries`). Every word gets a confidence (0-1, see
    `GOP_SCALE`), carried by its tags.

    Raises `InputError` (naming ``source``) when the transcript has no words, the alignment fails,
    the aligned words differ from the transcript, or `findings` lists something (the words' mean
    confidence under ``min_confidence``, a word far under the others, a long phone that does not
    fit, a pause that holds speech, phones a free phone decode explains far better, a line of one
    or two words that fits far worse scored against every senone): never returns partial tags.
    With ``force`` the findings are listed in ``flagged`` instead; a short line's all-senone
    alignment is in ``all_senones``.

    ``loop``: the free phone decode of the same audio, begun by the caller
    (``start_phone_loop(speech_input(samples, sample_rate))``) so that it runs beside the caller's
    work too; `align` begins it otherwise. Either way `align` ends it.
    """
    visemes = visemes or default_visemes()
    tokens = normalize(text)
    if not tokens:
        raise InputError("the transcript has no words to align", "--text")
    x, band = speech_band(samples, sample_rate)
    duration = len(x) / 16000
    pcm = to_int16(x).tobytes()
    owner: list[Token] = [t for t in tokens for _ in t.words]
    words = [w for t in tokens for w in t.words]
    dictionary = dictionary or {}

    if loop is not None and not loop.decodes(x):
        loop.cancel()
        raise ValueError("loop: a phone decode of other audio than samples")
    pending = loop or start_phone_loop(x)
    try:
        phones, word_times, oov, problems, all_senones, up_to = _aligned(
            pcm, x, words, owner, dictionary, source, duration, min_confidence, pending, band)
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
                     confidence, problems, all_senones, up_to)


def _aligned(pcm: bytes, x: np.ndarray, words: list[str], owner: list[Token],
             dictionary: dict[str, str], source: str, duration: float, min_confidence: float,
             pending: PendingLoop, band: float | None):
    """`align`'s search: the phones, word times, words that took espeak-ng's pronunciation, the
    checks' findings (``band``: where the recording's band ends, Hz, or None), for a short line
    its phones aligned again with every senone scored (else None), and `passes_up_to`."""
    aligned, oov = _align_words(pcm, words, dictionary, PAUSE_PROBS[0], source, duration)
    phones, word_times = _phones(aligned, owner)
    used = PAUSE_PROBS[0]
    for probs in PAUSE_PROBS[1:]:
        if loud_silence(phones, x)[1] < RETRY_LOUD_RUN:
            break
        # the aligner may have parked speech in a pause (its beam pruned the right path) and
        # squeezed the words after it: align again with pauses made less likely, and keep that
        # when it leaves no speech in a pause and keeps every quiet pause of the first
        try:
            again = _phones(_align_words(pcm, words, dictionary, probs, source, duration)[0], owner)
        except InputError:
            continue
        if loud_silence(again[0], x)[1] < RETRY_LOUD_RUN and _keeps_pauses(phones, again[0], x):
            phones, word_times = again
            used = probs
    all_senones = None
    if len(words) <= LIMIT["short_line_words"]:
        with suppress(InputError):  # the other checks judge it; this one needs the alignment
            all_senones = _phones(_align_words(pcm, words, dictionary, used, source, duration,
                                               all_senones=True)[0], owner)[0]
    loop = pending()
    phones = rate_words(phones, loop)
    return (phones, word_times, oov, findings(phones, x, min_confidence, loop, band, all_senones),
            all_senones, passes_up_to(phones, loop, all_senones))


def _align_words(pcm: bytes, words: list[str], dictionary: dict[str, str],
                 probs: tuple[float, float], source: str, duration: float, all_senones: bool = False):
    """pocketsphinx's alignment of ``words`` to ``pcm`` as (word, start frame, frames, score,
    phones) tuples (phones as (name, start, frames, score)), and the words that took espeak-ng's
    pronunciation; the wider beam is tried when the first fails. Raises `InputError` when
    neither aligns the transcript."""
    text, oov = _dictionary(words, dictionary)
    result, got = None, None
    for i in range(len(BEAMS)):
        result, got = _run(_decoder(text, i, probs, all_senones), pcm, words)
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


def _keeps_pauses(before: list[AlignedPhone], after: list[AlignedPhone], x: np.ndarray) -> bool:
    """Whether every quiet pause of ``before`` (at least `KEEP_PAUSE` s, no speech-loud run of
    `RETRY_LOUD_RUN`) is still, at least half of it, a pause in ``after``: a retry may give up a
    short breath to free a parked word, not a pause between sentences."""
    sils = [(p.start, p.end) for p in after if p.phoneme == "SIL"]
    level = speech_level(before, x)
    for p in before:
        if p.phoneme != "SIL" or p.end - p.start < KEEP_PAUSE or loud_run(p, x, level) >= RETRY_LOUD_RUN:
            continue
        kept = sum(max(0.0, min(p.end, b) - max(p.start, a)) for a, b in sils)
        if kept < 0.5 * (p.end - p.start):
            return False
    return True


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
        release = getattr(p, "release", None)
        if release is not None and t <= round(release, 6) <= e["end"]:
            e["release"] = round(release, 6)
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
