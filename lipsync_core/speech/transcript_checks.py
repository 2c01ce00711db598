"""What in an alignment its audio does not support: the transcript checks of `lipsync align`.

Each finding is one line naming its words or times (s); `findings` runs them all. Every limit is
a named rule of `transcript_rules` (``data/transcript_rules.toml``: threshold, unit, why), read
here as ``LIMIT[name]``; what each was read from (`benchmarks/alignment.py --roc`: right, wrong,
truncated and extra-word transcripts over 7 voices and 6 conditions, and held-out sentences) is
in docs/speech-measurements.md.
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
from lipsync_core.speech.transcript_rules import LIMIT

#: The default ``--min-confidence`` and the confidence scale, which the aligner, the batch and
#: the calibration read too (the rules `min_confidence` and `gop_scale`).
MIN_CONFIDENCE = LIMIT["min_confidence"]
GOP_SCALE = LIMIT["gop_scale"]
#: The aligner's shortest phone (s): three HMM states of one 10 ms frame each.
SHORTEST_PHONE = 3 * FRAME
#: Each phone's manner, for the ``held_*`` rules.
_MANNER = {**dict.fromkeys(("P", "B", "T", "D", "K", "G", "CH", "JH"), "stop"),
           **dict.fromkeys(("M", "N", "NG", "L", "R", "W", "Y"), "sonorant"),
           **dict.fromkeys(("F", "V", "S", "Z", "SH", "ZH", "TH", "DH"), "fricative"),
           "HH": "aspiration",
           **dict.fromkeys(("AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW",
                            "OY", "UH", "UW"), "vowel")}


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
    level (rule `word_drop`), long phones that do not fit (rule `long_phone`, and any phone held longer
    than its manner allows, the `held_*` rules: words were absorbed, where ``loop``, the free phone
    decode, hears `held_heard` phones in it), and pauses whose frames are speech (the `pause_*` rules)."""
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
    margin = LIMIT["word_drop"] + LIMIT["word_drop_per_decade"] * float(np.log10(max(len(gop), 10) / 10))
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
            (held >= LIMIT["long_phone"] and p.gop < LIMIT["long_phone_fit"]
             and (p.word_index == last or p.word_index in before_pause))
            or (manner is not None and held > LIMIT[f"held_{manner}"]
                and (p.gop < LIMIT["held_fit"] or manner == "aspiration")))
        if too_long and (not loop or speech_spanned(loop, p.start, p.end) >= LIMIT["held_heard"]):
            out.append(f"{_holds_missing(p)} (held {held:.2f} s)")
        elif (p.phoneme == "SIL" and p.end - p.start >= LIMIT["pause_length"] and p.gop is not None
              and (p.gop < LIMIT["pause_fit"] or p.gop < median - LIMIT["pause_below_median"])):
            out.append(f"{_unsaid(p)} (it fits silence poorly)")
    return out


def speech_in_pauses(phones: list[AlignedPhone], x: np.ndarray) -> list[str]:
    """The aligned pause holding a run of at least rule `speech_in_pause` s of frames as loud as the
    words (``x``: the audio, 16 kHz mono), one line, or nothing."""
    pause, run = loud_silence(phones, x)
    if pause is None or run < LIMIT["speech_in_pause"]:
        return []
    return [f"{_unsaid(pause)} ({run:.2f} s of it as loud as the words)"]


def against_loop(phones: list[AlignedPhone], loop: list[LoopPhone],
                 band: float | None = None) -> list[str]:
    """What the free phone decode of the same audio (``loop``, `phoneloop.phone_loop`) says the
    alignment's ``phones`` miss, one line each (times in s): phones that fit far worse on average
    than the decode (rule `loop_fit`), single phones that hold several of its phones (rule `absorbed`), and
    pauses where it hears speech (rule `heard_in_pause`), a last word that holds the missing words of
    a truncated transcript (the `ending_*` rules), words the audio lacks crammed against either
    end of the line (the `crammed_*` rules; ``band``: where the recording's band ends, Hz, None for a
    full band, rule `out_of_band`), and a word said differently, as a run of phones fitting far
    worse than the rest of the line (the `substituted_*` rules)."""
    if not loop:
        return []
    scores = frame_scores(loop)
    rated = [(p, d) for p in phones if p.phoneme != "SIL" and p.gop is not None
             and (d := llr(p.gop, p.start, p.end, scores)) is not None]
    if not rated:
        return []
    out = []
    mean = float(np.mean([d for _, d in rated]))
    if mean < LIMIT["loop_fit"]:
        out.append(f"the transcript does not fit the audio: its phones fit {-mean:.0f} per frame "
                   f"worse than a free phone decode of it (limit {-LIMIT['loop_fit']:g})")
    absorbing: set[int | None] = set()
    for p, d in rated:
        # the span count walks the whole decode: only for phones a tier could refuse
        spans = [n for n, least, worst in LIMIT["absorbed"] if p.end - p.start >= least and d < worst]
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
                and (n := speech_spanned(loop, p.start, p.end)) >= LIMIT["heard_in_pause"]
                and (d := llr(p.gop, p.start, p.end, scores)) is not None
                and d < LIMIT["heard_in_pause_fit"]):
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
    """The `stretched_*` rules' finding for the whole transcript, if it has one."""
    worst, most, least = LIMIT["stretched_fit"], LIMIT["stretched_share"], LIMIT["stretched_runs"]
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
    """The `ending_*` rules' finding for the transcript's last word, if it has one and no phone of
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
    if extra < LIMIT["ending_extra"] or _frame_mean(fits) >= LIMIT["ending_fit"]:
        return []
    return [f"the last word {own[0].word!r} at {a:.2f}-{b:.2f} s holds {extra} phones of a free "
            "decode more than its own, fitting it better (words missing from the end of the "
            "transcript?)"]


def _crammed_edges(rated: list[tuple[AlignedPhone, float]], band: float | None = None) -> list[str]:
    """The `crammed_*` rules' findings, for the transcript's first words and its last (``band``:
    `against_loop`'s)."""
    narrow = band is not None and band < LIMIT["out_of_band"]
    unseen = frozenset(LIMIT["out_of_band_phones"]) if narrow else frozenset()
    words, least, worst = LIMIT["crammed_words"], LIMIT["crammed_phones"], LIMIT["crammed_fit"]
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
    """The `substituted_*` rules' findings for runs of phones (pauses skipped) fitting far worse than the
    line's median phone, where none of a run's words was ``named`` already (a phone found
    holding missing words fits worse too)."""
    slack, least, most = LIMIT["substituted_fit"], LIMIT["substituted_run"], LIMIT["substituted_total"]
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
    (``all_senones``, pauses left out) against the free phone decode ``loop`` (the `short_line_*` rules);
    None where the decode has no frames under its phones."""
    scores = frame_scores(loop)
    parts = [(llr(p.gop, p.start, p.end, scores), p.end - p.start) for p in all_senones
             if p.phoneme != "SIL" and p.gop is not None]
    if not scores.size or not any(d is not None for d, _ in parts):
        return None
    return _frame_mean(parts)


def short_line_limit(min_confidence: float = MIN_CONFIDENCE) -> float:
    """The lowest `all_senone_fit` (per frame) a short line may have at ``min_confidence``
    (the `short_line_*` rules); -inf at 0, where nothing is refused."""
    if min_confidence <= 0.0:
        return -math.inf
    return LIMIT["short_line_power"] * GOP_SCALE * math.log(min_confidence)


def short_line(all_senones: list[AlignedPhone], loop: list[LoopPhone],
               min_confidence: float = MIN_CONFIDENCE) -> list[str]:
    """The `short_line_*` rules' finding (one line, or none) for a short line's alignment with every senone
    scored (``all_senones``) against the free phone decode ``loop`` (`all_senone_fit`)."""
    fit = all_senone_fit(all_senones, loop)
    limit = short_line_limit(min_confidence)
    if fit is None or fit >= limit:
        return []
    return [f"the line does not fit the audio: scored against every senone, its phones fit {-fit:.0f} "
            f"per frame worse than a free phone decode (limit {-limit:.0f} for lines of "
            f"{LIMIT['short_line_words']} words or fewer at --min-confidence {min_confidence:g})"]


def passes_up_to(phones: list[AlignedPhone], loop: list[LoopPhone],
                 all_senones: list[AlignedPhone] | None = None) -> float:
    """The highest ``--min-confidence`` (0-1) at which the two rules it sets pass the alignment:
    the words' `mean_confidence` and, for a short line aligned again with every senone scored
    (``all_senones``), `short_line` (whose fit, as exp(fit / (LIMIT["short_line_power"] * GOP_SCALE)), must
    reach the setting). The other findings do not depend on the setting."""
    return setting_limit(mean_confidence(phones),
                         all_senone_fit(all_senones, loop) if all_senones is not None else None)


def setting_limit(mean_conf: float, fit: float | None) -> float:
    """`passes_up_to` from its two parts: the words' mean confidence (0-1) and a short line's
    `all_senone_fit` (LLR per frame; None for a longer line)."""
    if fit is None:
        return mean_conf
    return min(mean_conf, math.exp(fit / (LIMIT["short_line_power"] * GOP_SCALE)))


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
    """The longest run (s) of 10 ms frames in ``p`` louder than rule `loud_ratio` of ``level``."""
    seg = x[int(p.start * 16000):int(p.end * 16000)]
    frames = seg[: len(seg) // 160 * 160].reshape(-1, 160)
    loud = np.sqrt((frames * frames).mean(axis=1)) > LIMIT["loud_ratio"] * level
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
