"""What in an alignment its audio does not support: the transcript checks of `lipsync align`.

Each finding is one line naming its words or times (s); `findings` runs them all. The limits come
from `benchmarks/alignment.py --roc` (docs/speech.md): right, wrong, truncated and extra-word
transcripts over 7 voices (natural recordings among them) and 6 conditions, and a held-out set of
sentences (`--skip`).
"""

from __future__ import annotations

import math
import statistics

import numpy as np

from lipsync_core.speech.alignment import AlignedPhone
from lipsync_core.speech.phoneloop import (
    LoopPhone,
    frame_scores,
    llr,
    phone_loop,
    speech_spanned,
    speech_spanned_each,
)
from lipsync_core.speech.sphinx import FRAME

#: Goodness of pronunciation (GOP) of a stretch of the alignment: its acoustic score per 10 ms
#: frame (units: pocketsphinx's scaled log, base 1.0001 shifted 10 bits). pocketsphinx scores a
#: frame against the best senone it computed for it, and an alignment computes only its own
#: states' senones, so this is relative to the transcript's neighbourhood (0 = the aligned state
#: is the best of those), not to what the audio best matches: that reference is the free phone
#: decode (`lipsync_core.speech.phoneloop`). A word's confidence is exp(LLR / GOP_SCALE), capped
#: at 1, where LLR is its GOP less the free decode's over the same frames (`rate_words`).
GOP_SCALE = 50.0
#: A transcript whose words' mean confidence (geometric: exp(mean capped LLR / GOP_SCALE)) is
#: under this does not fit the audio (``--min-confidence``): a mean LLR of -35 per frame. Right
#: transcripts' lowest: -23 over the ROC's cases, -27 on its held-out sentences, -33 over all 46
#: benchmark sentences (espeak-ng, clean; Festival's voices -16 at worst). At 0.55 two of those
#: 46 right lines would be refused, and the ROC gains one wrong transcript.
MIN_CONFIDENCE = 0.5
#: A word whose GOP is this far under the recording's median word is not in the audio: the
#: reference is the recording itself, so a noisy room or a synthetic voice that the acoustic model
#: fits less well lowers every word alike and trips nothing. The margin grows by WORD_DROP[1] per
#: tenfold of words past ten, since a long recording's worst word is worse by chance alone.
#: A word of one phone ('a', 'I', 'oh') is not judged so: squeezed to the aligner's 30 ms it
#: cannot be told from one said in passing, and either way it moves the mouth for 30 ms. Such
#: words alone refused right lines 4 times over 12 stored ROC runs (the 'I' opening a line in
#: reverberation, an 'a' at 220 wpm and through the codec), and no wrong, truncated or
#: extra-word line depended on one (the ROC's extra words, "right away", have 3 phones each,
#: so that side is barely tested).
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
#: Where the free phone decode of the audio is at hand, a phone held too long (HELD_PHONE,
#: LONG_PHONE) has absorbed words only if the decode hears at least HELD_HEARD speech phones in
#: it: a stop's long closure under noise it hears as silence or as one phone. Over the ROC's five
#: sets and the 46 sentences' right lines, the held phones that alone refused a wrong or truncated
#: line held 2-13 of the decode's phones; the four right lines this spares held 0 or 1 (stops of
#: 0.40-0.48 s at 120 wpm under 10 dB, a final ER of 0.38 s).
HELD_HEARD = 2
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
#: not fit the audio (the right transcripts' lowest over the ROC's cases and sentences 6-11:
#: -31; the wrong ones that the confidence rules let through reach -64), and a phone has
#: absorbed words the transcript lacks when it spans at least as many of the decode's speech
#: phones as one of ABSORBED's rules asks (spans, for a phone at least this long in s) while
#: fitting worse per frame than it allows. Five anywhere: right transcripts' most is 4, where a
#: short phone is heard as a few, bar one 0.52 s DH under 10 dB of noise that spans 5 and is
#: refused; a truncated line's last phone spans 5-8. Four in a phone of 0.35 s or more: right
#: transcripts' phones that span 4 are 0.09-0.26 s long (the decode chattering), and of 0.3 s or
#: more they span at most 3 (over the ROC's cases and the held-out sentences); wrong and
#: truncated transcripts the other rules let through held 4 in 0.40-0.55 s at -25 to -40 (a
#: natural recording's last UW taking the missing "to do", a card phrase's N or V taking another
#: word). On sentences no rule was read from (the ROC's 27-32) it refused one truncated line
#: more and one right line, a clean 0.41 s IY that fits 50 worse than the decode
#: (docs/speech.md). Three in a phone of 0.25 s or more, fitting far worse: right transcripts'
#: such phones fit at worst 44 under the decode (over the ROC's cases, both held-out sets and all
#: 46 sentences' right lines); a wrong word stretched over a card phrase's other word, or a stop
#: holding a truncated line's missing words, 70-80 under it. On sentences 33-44, unseen, it
#: refused three truncations more and one right line (a 0.29 s AH through the codec, 61 under).
LOOP_FIT = -35.0
#: Eight anywhere, or four in a phone of 0.45 s or more, fitting at all worse (10 per frame):
#: right transcripts' phones span at most 5, and their phones of 0.45 s or more that span 4
#: fit 27 worse (refused by the first rule; over the ROC's cases and its six held-out sets); a
#: two-word line over a whole sentence held 14 in one 1.6 s vowel, 18 under the decode, a
#: truncated line's final "so" of 0.74 s in reverberation 4 at 15-20 under it, a D of 0.38 s
#: at 220 wpm 8: near the other rules' limits and under them.
ABSORBED = ((5, 0.0, -25.0), (4, 0.35, -20.0), (3, 0.25, -50.0), (8, 0.0, -10.0), (4, 0.45, -10.0))
#: A short transcript spread evenly over a longer line absorbs the missing words a phone or two
#: at a time, under every per-phone rule: its runs of phones that fit more than STRETCHED[0] per
#: frame worse than the free decode hold, beyond their own count, at least STRETCHED[1] of the
#: decode's speech phones per speech phone of the transcript, in at least STRETCHED[2] separate
#: runs (one phone or word the decode chatters over is not a line stretched; the rules above
#: judge those). Right transcripts reach 0.36 (over the ROC's cases and its six held-out sets;
#: 120 wpm speech through the codec); "Can you keep" over "Can you keep a secret?" in
#: reverberation, 0.50-0.75.
STRETCHED = (-20.0, 0.45, 2)
#: The transcript's last word has absorbed the words after it when it spans at least
#: ENDING_ABSORBED[0] more of the free decode's speech phones than it has phones of its own while
#: fitting worse than ENDING_ABSORBED[1] per frame: right transcripts' last words span at most 3
#: more (the decode splitting a long vowel or a release), truncated lines whose missing words
#: went into the last word's phones, a few each, 4-6.
ENDING_ABSORBED = (4, -25.0)
#: Words at either end that the audio lacks are crammed against the edge of the speech: the first
#: or the last CRAMMED_EDGE[0] words hold at least CRAMMED_EDGE[1] phones of the aligner's
#: shortest (3 frames) that fit more than CRAMMED_EDGE[2] per frame worse than the free decode.
#: Right transcripts' first and last two words hold at most one such phone (a short release or
#: glide in noise; 46 of 1582 right lines over the ROC's cases, its four held-out sets and all 46
#: sentences' right lines); a line with two words too many at the end holds 2-3 ("right away": R
#: and W at -110 to -190), a card phrase read over a shorter one 2 ("four queen" in "ten").
CRAMMED_EDGE = (2, 2, -90.0)
#: A word said differently from the transcript (an actor's ad-lib, one word for another) leaves
#: the transcript's word phones that fit far worse than the rest of the line: a run of at least
#: SUBSTITUTED[1] consecutive phones (pauses skipped) each fitting more than SUBSTITUTED[0] per
#: frame worse than the line's median phone (against the free decode), by more than
#: SUBSTITUTED[2] frames' worth of LLR beyond that in all (three phones of 70 ms at 80 under the
#: median: a word, not one phone's slip). Right lines' poorly fitting runs are mostly one or two
#: phones long (espeak-ng's EY of 'came' fits 80-100 under the decode over 0.2 s in every right
#: line that has it: a run of any length refused eleven right lines of sentences 21-26); their
#: runs of three reach 536 (Festival's kal at 10 dB SNR, refused at the first limit of 500, read
#: off sentences 0-26) and 675 (a line refused by another rule) over sentences 0-38's 1578.
#: A word squeezed into 30 ms phones inside the line, as `CRAMMED_EDGE` judges at its edges, was
#: left out: two such phones at 100-120 under the decode are in right lines at 10 dB SNR too.
SUBSTITUTED = (40.0, 3, 800.0)
#: A line of at most SHORT_LINE[0] words computes so few senones that its own scale (`GOP_SCALE`)
#: flatters any transcript ("Okay." over "Help!" fits 18 per frame *better* than the free decode).
#: Such a line is aligned again with every senone scored, so that each frame is scored against
#: the best senone of the whole model (the standard GOP), and its phones' fit against the free
#: decode (`all_senone_fit`, on the decode's own scale, which stands in for how well the model
#: fits the recording at all), as a confidence exp(fit / GOP_SCALE), must reach the minimum
#: confidence to the power SHORT_LINE[1]: at the default 0.5, 0.25, a fit of -69 per frame
#: (`short_line_limit`). Right lines of one or two words (benchmarks/short_lines.txt, 7 voices,
#: 6 conditions) reach -64 (espeak-ng through the codec; Festival -59, natural digits -41); wrong
#: ones sit at a median -67, and a fifth of those the other rules pass are under the limit.
#: So ``--min-confidence`` tightens short lines too: at 0.6 (-51) the natural digits held out
#: from tuning refuse all but 4-5 of 60 wrong ones, and 0-1 of 60 right ones, where the synthetic
#: voices lose 79 of 1008 right short lines. Against a decode with every senone scored too (one
#: scale on both sides) right and wrong lines overlap more (at the right lines' lowest, 427 of
#: 1008 wrong ones pass, against 366). Longer lines are left to the other rules: their own scale
#: is fair there, and the second alignment would cost a 4 s line ~0.3 s.
SHORT_LINE = (2, 2.0)
#: A sibilant's cue is frication above 4 kHz: in a recording whose band ends below
#: OUT_OF_BAND[0] Hz (a telephone line ends at 3.4, `audio.empty_above`) the aligner cannot find
#: OUT_OF_BAND[1]'s phones and squeezes them, so `CRAMMED_EDGE` does not count them there: a
#: final S of 'soup' or '7' squeezed beside one other phone refused three right lines through a
#: telephone line, the only cases of 137 where it decided (docs/speech.md).
OUT_OF_BAND = (4500.0, frozenset({"S", "Z"}))
#: The aligner's shortest phone (s): three HMM states of one 10 ms frame each.
SHORTEST_PHONE = 3 * FRAME
#: A pause that holds at least HEARD_IN_PAUSE[0] of the free decode's speech phones and fits
#: worse than HEARD_IN_PAUSE[1] per frame holds words the transcript lacks (right transcripts'
#: pauses hold at most 2, a breath or a stop's release the decode hears as a phone, over the
#: ROC's cases and the held-out sentences; the missing words of a truncated line under noise or
#: reverberation, which the loudness rule cannot tell from the noise, are heard as 3-4).
HEARD_IN_PAUSE = (3, -10.0)
#: A 10 ms frame is speech-loud above this fraction of the median speech phone's RMS (here and in
#: the aligner's retry, its test for speech parked in a pause).
LOUD_RATIO = 0.35


def _frame_mean(parts: list[tuple[float | None, float]]) -> float:
    """The mean of (value per frame, seconds) parts, weighted by time (None parts left out)."""
    kept = [(v, max(t, FRAME)) for v, t in parts if v is not None]
    return sum(v * t for v, t in kept) / sum(t for _, t in kept) if kept else 0.0


def rate_words(phones: list[AlignedPhone], loop: list[LoopPhone]) -> list[AlignedPhone]:
    """``phones`` with each word's confidence set from the free phone decode ``loop``:
    exp(LLR / `GOP_SCALE`), capped at 1, LLR being the word's phones' log-likelihood ratio per
    frame against the decode over the same frames (0 where the transcript explains the audio as
    well as any phones do; a word with no frames in the decode keeps exp(GOP / `GOP_SCALE`))."""
    from dataclasses import replace

    scores = frame_scores(loop)
    parts: dict[int, list[tuple[float | None, float]]] = {}
    for p in phones:
        if p.word_index is not None and p.phoneme != "SIL" and p.gop is not None:
            d = llr(p.gop, p.start, p.end, scores) if scores.size else None
            parts.setdefault(p.word_index, []).append((d, p.end - p.start))
    conf = {i: round(float(np.exp(min(_frame_mean(ps), 0.0) / GOP_SCALE)), 4)
            for i, ps in parts.items() if any(d is not None for d, _ in ps)}
    return [replace(p, confidence=conf[p.word_index]) if p.word_index in conf else p
            for p in phones]


def _holds_missing(p: AlignedPhone) -> str:
    """The subject of every finding that a phone has absorbed words (`merged` joins them)."""
    return (f"{p.phoneme} of {p.word!r} at {p.start:.2f}-{p.end:.2f} s seems to hold words missing "
            "from the transcript")


def _unsaid(pause: AlignedPhone) -> str:
    """The subject of every finding that an aligned pause holds speech (`merged` joins them)."""
    return (f"speech at {pause.start:.2f}-{pause.end:.2f} s, aligned as a pause, is not in the "
            "transcript")


def merged(lines: list[str]) -> list[str]:
    """``lines`` with those that share a subject (the text before " (", each ending in its
    evidence in parentheses) joined into one, their evidence in order: the checks judge one pause
    or phone several ways, and one line each said the same thing up to three times."""
    out: dict[str, list[str]] = {}
    for line in lines:
        subject, sep, evidence = line.partition(" (")
        if sep and line.endswith(")"):
            out.setdefault(subject, []).append(evidence[:-1])
        else:
            out.setdefault(line, [])
    return [f"{subject} ({'; '.join(dict.fromkeys(ev))})" if ev else subject
            for subject, ev in out.items()]


def mean_confidence(phones: list[AlignedPhone]) -> float:
    """The words' mean confidence (geometric, 0-1; 1 for a line without rated words), which
    ``--min-confidence`` bounds."""
    conf = {p.word_index: p.confidence for p in phones
            if p.word_index is not None and p.confidence is not None}
    return float(np.exp(np.mean(np.log(np.maximum(list(conf.values()), 1e-9))))) if conf else 1.0


def implausible(phones: list[AlignedPhone], min_confidence: float = MIN_CONFIDENCE,
                loop: list[LoopPhone] | None = None) -> list[str]:
    """What in an alignment the audio does not support, one line each (times in s): a transcript
    whose words' mean confidence is under ``min_confidence``, words far under the recording's own
    level (`WORD_DROP`), long phones that do not fit (`LONG_PHONE`, and any phone held longer
    than its manner allows, `HELD_PHONE`: words were absorbed, where ``loop``, the free phone
    decode, hears `HELD_HEARD` phones in it), and pauses whose frames are speech (`PAUSE`)."""
    out = []
    words: dict[int, list[AlignedPhone]] = {}
    for p in phones:
        if p.word_index is not None:
            words.setdefault(p.word_index, []).append(p)
    if not words:
        return out
    gop = {i: _frame_mean([(p.gop, p.end - p.start) for p in ps]) for i, ps in words.items()}
    median = statistics.median(gop.values())
    conf = {i: ps[0].confidence for i, ps in words.items() if ps[0].confidence is not None}
    mean_conf = mean_confidence(phones)

    def named(ids):
        return ", ".join(f"{words[i][0].word!r} {words[i][0].start:.2f}-{words[i][-1].end:.2f} s "
                         f"({words[i][0].confidence:.2f})" for i in ids)
    if mean_conf < min_confidence:
        worst = sorted(conf, key=conf.get)[:5]
        out.append(f"the transcript does not fit the audio: its words' mean confidence is "
                   f"{mean_conf:.2f} (< {min_confidence:g}); least supported: {named(sorted(worst))}")
    margin = WORD_DROP[0] + WORD_DROP[1] * float(np.log10(max(len(gop), 10) / 10))
    dropped = [i for i, g in gop.items() if g < median - margin
               and sum(p.phoneme != "SIL" for p in words[i]) > 1]
    if dropped:
        out.append(f"words the audio does not have (far under the recording's other words): "
                   f"{named(dropped)}")
    last = max(words)
    before_pause = {phones[k].word_index for k in range(len(phones) - 1)
                    if phones[k + 1].phoneme == "SIL" and phones[k].word_index is not None}
    for p in phones:
        held = p.end - p.start
        manner = _MANNER.get(p.phoneme)
        too_long = p.phoneme != "SIL" and p.gop is not None and (
            (held >= LONG_PHONE[0] and p.gop < LONG_PHONE[1]
             and (p.word_index == last or p.word_index in before_pause))
            or (manner is not None and held > HELD_PHONE[manner]
                and (p.gop < HELD_GOP or manner == "aspiration")))
        if too_long and (not loop or speech_spanned(loop, p.start, p.end) >= HELD_HEARD):
            out.append(f"{_holds_missing(p)} (held {held:.2f} s)")
        elif (p.phoneme == "SIL" and p.end - p.start >= PAUSE[0] and p.gop is not None
              and (p.gop < PAUSE[1] or p.gop < median - PAUSE[2])):
            out.append(f"{_unsaid(p)} (it fits silence poorly)")
    return out


def speech_in_pauses(phones: list[AlignedPhone], x: np.ndarray) -> list[str]:
    """The aligned pause holding a run of at least `SPEECH_IN_PAUSE` s of frames as loud as the
    words (``x``: the audio, 16 kHz mono), one line, or nothing."""
    pause, run = loud_silence(phones, x)
    if pause is None or run < SPEECH_IN_PAUSE:
        return []
    return [f"{_unsaid(pause)} ({run:.2f} s of it as loud as the words)"]


def against_loop(phones: list[AlignedPhone], loop: list[LoopPhone],
                 band: float | None = None) -> list[str]:
    """What the free phone decode of the same audio (``loop``, `phoneloop.phone_loop`) says the
    alignment's ``phones`` miss, one line each (times in s): phones that fit far worse on average
    than the decode (`LOOP_FIT`), single phones that hold several of its phones (`ABSORBED`), and
    pauses where it hears speech (`HEARD_IN_PAUSE`), a last word that holds the missing words of
    a truncated transcript (`ENDING_ABSORBED`), words the audio lacks crammed against either
    end of the line (`CRAMMED_EDGE`; ``band``: where the recording's band ends, Hz, None for a
    full band, `OUT_OF_BAND`), and a word said differently, as a run of phones fitting far
    worse than the rest of the line (`SUBSTITUTED`)."""
    if not loop:
        return []
    scores = frame_scores(loop)
    rated = [(p, d) for p in phones if p.phoneme != "SIL" and p.gop is not None
             and (d := llr(p.gop, p.start, p.end, scores)) is not None]
    if not rated:
        return []
    out = []
    mean = float(np.mean([d for _, d in rated]))
    if mean < LOOP_FIT:
        out.append(f"the transcript does not fit the audio: its phones fit {-mean:.0f} per frame "
                   f"worse than a free phone decode of it (limit {-LOOP_FIT:g})")
    absorbing: set[int | None] = set()
    for p, d in rated:
        # the span count walks the whole decode: only for phones a tier could refuse
        spans = [n for n, least, worst in ABSORBED if p.end - p.start >= least and d < worst]
        if spans and (n := speech_spanned(loop, p.start, p.end)) >= min(spans):
            absorbing.add(p.word_index)
            out.append(f"{_holds_missing(p)} (it holds {n} phones of a free decode that fit it "
                       "better)")
    ending = _ending_absorbed(phones, rated, loop, absorbing)
    # the line as a whole, only where no phone or last word was found holding the missing words
    out += ending or ([] if absorbing else _stretched(phones, rated, loop))
    out += _crammed_edges(rated, band)
    out += _poor_runs(rated, absorbing)
    for p in phones:
        if (p.phoneme == "SIL" and p.gop is not None
                and (n := speech_spanned(loop, p.start, p.end)) >= HEARD_IN_PAUSE[0]
                and (d := llr(p.gop, p.start, p.end, scores)) is not None and d < HEARD_IN_PAUSE[1]):
            out.append(f"{_unsaid(p)} (a free phone decode hears {n} phones there)")
    return out


def _runs(items: list, keep) -> list[list]:
    """The maximal runs of consecutive ``items`` for which ``keep`` holds."""
    runs: list[list] = [[]]
    for item in items:
        if keep(item):
            runs[-1].append(item)
        elif runs[-1]:
            runs.append([])
    return [r for r in runs if r]


def _stretched(phones: list[AlignedPhone], rated: list[tuple[AlignedPhone, float]],
               loop: list[LoopPhone]) -> list[str]:
    """`STRETCHED`'s finding for the whole transcript, if it has one."""
    worst, most, least = STRETCHED
    poor = {id(p) for p, d in rated if d < worst}
    # runs of poorly fitting phones, so that no decoded phone counts twice
    runs = _runs(phones, lambda p: id(p) in poor)
    if len(runs) < least:
        return []
    spans = speech_spanned_each(loop, [r[0].start for r in runs], [r[-1].end for r in runs])
    extra = spans - np.array([len(r) for r in runs])
    held = int(extra[extra > 0].sum())
    if int((extra > 0).sum()) < least or held < most * len(rated):
        return []
    return [f"the transcript is stretched over the audio: {int((extra > 0).sum())} stretches of "
            f"its phones hold {held} phones of a free decode beyond their own {len(rated)}, which "
            "fit them better (words missing from the transcript?)"]


def _ending_absorbed(phones: list[AlignedPhone], rated: list[tuple[AlignedPhone, float]],
                     loop: list[LoopPhone], named: set[int | None]) -> list[str]:
    """`ENDING_ABSORBED`'s finding for the transcript's last word, if it has one and no phone of
    it was ``named`` (word indices) already."""
    last = max((p.word_index for p in phones if p.word_index is not None), default=None)
    if last is None or last in named:
        return []
    own = [p for p in phones if p.word_index == last and p.phoneme != "SIL"]
    fits = [(d, p.end - p.start) for p, d in rated if p.word_index == last]
    if not own or not fits:
        return []
    a, b = own[0].start, own[-1].end
    extra = speech_spanned(loop, a, b) - len(own)
    if extra < ENDING_ABSORBED[0] or _frame_mean(fits) >= ENDING_ABSORBED[1]:
        return []
    return [f"the last word {own[0].word!r} at {a:.2f}-{b:.2f} s holds {extra} phones of a free "
            "decode more than its own, fitting it better (words missing from the end of the "
            "transcript?)"]


def _crammed_edges(rated: list[tuple[AlignedPhone, float]], band: float | None = None) -> list[str]:
    """`CRAMMED_EDGE`'s findings, for the transcript's first words and its last (``band``:
    `against_loop`'s)."""
    unseen = OUT_OF_BAND[1] if band is not None and band < OUT_OF_BAND[0] else frozenset()
    words, least, worst = CRAMMED_EDGE
    indices = [p.word_index for p, _ in rated if p.word_index is not None]
    if not indices:
        return []
    first, last = min(indices), max(indices)
    out = []
    for where, edge in (("first", lambda w: w < first + words), ("last", lambda w: w > last - words)):
        span = [(p, d) for p, d in rated if p.word_index is not None and edge(p.word_index)]
        crammed = [p for p, d in span if p.end - p.start <= SHORTEST_PHONE + 1e-6 and d < worst
                   and p.phoneme not in unseen]
        if len(crammed) < least:
            continue
        a, b = span[0][0].start, span[-1][0].end
        out.append(f"the transcript's {where} words ({a:.2f}-{b:.2f} s) are "
                   "not in the audio: " + ", ".join(f"{p.phoneme} of {p.word!r}" for p in crammed)
                   + " squeezed into 30 ms each and fitting far worse than a free decode "
                   f"({'extra' if where == 'last' else 'wrong'} words?)")
        if last - first < words:  # a short line: both edges are the same words
            break
    return out


def _poor_runs(rated: list[tuple[AlignedPhone, float]], named: set[int | None]) -> list[str]:
    """`SUBSTITUTED`'s findings for runs of phones (pauses skipped) fitting far worse than the
    line's median phone, where none of a run's words was ``named`` already (a phone found
    holding missing words fits worse too)."""
    slack, least, most = SUBSTITUTED
    median = statistics.median(d for _, d in rated)
    out = []
    for run in _runs(rated, lambda pd: pd[1] < median - slack):
        excess = sum((median - d - slack) * max(p.end - p.start, FRAME) / FRAME for p, d in run)
        if len(run) < least or excess <= most or any(p.word_index in named for p, _ in run):
            continue
        fit = _frame_mean([(d, p.end - p.start) for p, d in run])
        said = " ".join(dict.fromkeys(repr(p.word) for p, _ in run if p.word is not None))
        out.append(f"{said} at {run[0][0].start:.2f}-{run[-1][0].end:.2f} s does not match what "
                   f"was said: {len(run)} phones fitting {median - fit:.0f} per frame worse than the "
                   "line's median phone against a free decode (another word said?)")
    return out


def all_senone_fit(all_senones: list[AlignedPhone], loop: list[LoopPhone]) -> float | None:
    """The frame-weighted LLR per frame of an alignment made with every senone scored
    (``all_senones``, pauses left out) against the free phone decode ``loop`` (`SHORT_LINE`);
    None where the decode has no frames under its phones."""
    scores = frame_scores(loop)
    parts = [(llr(p.gop, p.start, p.end, scores), p.end - p.start) for p in all_senones
             if p.phoneme != "SIL" and p.gop is not None]
    if not scores.size or not any(d is not None for d, _ in parts):
        return None
    return _frame_mean(parts)


def short_line_limit(min_confidence: float = MIN_CONFIDENCE) -> float:
    """The lowest `all_senone_fit` (per frame) a short line may have at ``min_confidence``
    (`SHORT_LINE`); -inf at 0, where nothing is refused."""
    if min_confidence <= 0.0:
        return -math.inf
    return SHORT_LINE[1] * GOP_SCALE * math.log(min_confidence)


def short_line(all_senones: list[AlignedPhone], loop: list[LoopPhone],
               min_confidence: float = MIN_CONFIDENCE) -> list[str]:
    """`SHORT_LINE`'s finding (one line, or none) for a short line's alignment with every senone
    scored (``all_senones``) against the free phone decode ``loop`` (`all_senone_fit`)."""
    fit = all_senone_fit(all_senones, loop)
    limit = short_line_limit(min_confidence)
    if fit is None or fit >= limit:
        return []
    return [f"the line does not fit the audio: scored against every senone, its phones fit {-fit:.0f} "
            f"per frame worse than a free phone decode (limit {-limit:.0f} for lines of "
            f"{SHORT_LINE[0]} words or fewer at --min-confidence {min_confidence:g})"]


def passes_up_to(phones: list[AlignedPhone], loop: list[LoopPhone],
                 all_senones: list[AlignedPhone] | None = None) -> float:
    """The highest ``--min-confidence`` (0-1) at which the two rules it sets pass the alignment:
    the words' `mean_confidence` and, for a short line aligned again with every senone scored
    (``all_senones``), `short_line` (whose fit, as exp(fit / (SHORT_LINE[1] * GOP_SCALE)), must
    reach the setting). The other findings do not depend on the setting."""
    return setting_limit(mean_confidence(phones),
                         all_senone_fit(all_senones, loop) if all_senones is not None else None)


def setting_limit(mean_conf: float, fit: float | None) -> float:
    """`passes_up_to` from its two parts: the words' mean confidence (0-1) and a short line's
    `all_senone_fit` (LLR per frame; None for a longer line)."""
    return mean_conf if fit is None else min(mean_conf, math.exp(fit / (SHORT_LINE[1] * GOP_SCALE)))


def findings(phones: list[AlignedPhone], x: np.ndarray, min_confidence: float = MIN_CONFIDENCE,
             loop: list[LoopPhone] | None = None, band: float | None = None,
             all_senones: list[AlignedPhone] | None = None) -> list[str]:
    """Everything the checks find in an alignment (``x``: the audio, 16 kHz mono): `implausible`,
    `speech_in_pauses`, `against_loop` (``loop``: the free phone decode of ``x``, decoded here
    when not given, ~0.07 s per second of audio; ``band``: where the recording's band ends, Hz,
    None for a full band) and, for a short line aligned again with every senone scored
    (``all_senones``), `short_line` (at ``min_confidence``, as `implausible`'s mean-confidence
    rule; 0 leaves both out); one line per phone, pause or rule (`merged`)."""
    loop = phone_loop(x) if loop is None else loop
    return merged(implausible(phones, min_confidence, loop) + speech_in_pauses(phones, x)
                  + against_loop(phones, loop, band)
                  + (short_line(all_senones, loop, min_confidence) if all_senones is not None else []))


def _rms(x: np.ndarray, a: float, b: float) -> float:
    seg = x[int(a * 16000):int(b * 16000)]
    return float(np.sqrt(np.mean(seg * seg))) if seg.size else 0.0


def speech_level(phones: list[AlignedPhone], x: np.ndarray) -> float:
    """The median RMS of the speech phones."""
    speech = [p for p in phones if p.phoneme != "SIL"]
    # statistics, not numpy: np.median imports numpy.ma (~20 ms of a one-line command)
    return statistics.median(_rms(x, p.start, p.end) for p in speech) if speech else 0.0


def loud_run(p: AlignedPhone, x: np.ndarray, level: float) -> float:
    """The longest run (s) of 10 ms frames in ``p`` louder than `LOUD_RATIO` of ``level``."""
    seg = x[int(p.start * 16000):int(p.end * 16000)]
    frames = seg[: len(seg) // 160 * 160].reshape(-1, 160)
    loud = np.sqrt((frames * frames).mean(axis=1)) > LOUD_RATIO * level
    run = best = 0
    for flag in loud:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best * FRAME


def loud_silence(phones: list[AlignedPhone], x: np.ndarray) -> tuple[AlignedPhone | None, float]:
    """The aligned silence holding the longest run of speech-loud frames (`loud_run`), and that
    run in seconds."""
    level = speech_level(phones, x)
    worst: tuple[AlignedPhone | None, float] = (None, 0.0)
    for p in phones:
        if p.phoneme == "SIL" and (run := loud_run(p, x, level)) > worst[1]:
            worst = (p, run)
    return worst
