"""Does `lipsync align` refuse a transcript that does not fit the audio, and only then?

    .venv/bin/python benchmarks/alignment.py --roc [--limit N]    # prints this module's table

Cases: sentences of benchmarks/sentences.txt spoken by espeak-ng (160 wpm; 120 and 220 wpm; pitch
30 and 70) and Festival's slt and kal, plus the natural human recordings of
`benchmarks/natural_speech.py`; each clean, with white noise at 30, 20 and 10 dB SNR, with
reverberation (an exponentially decaying noise tail, RT60 0.5 s) and through a lossy codec (Ogg
Vorbis at its lowest quality). Each against six transcripts: the right one, a wrong one (the next
sentence's), a truncated one (the last two words dropped), one with two extra words, one with a
word substituted (`substituted`: an actor's ad-lib, the error the line-level checks catch least)
and one missing a word inside the line (`omitted`: truncation's mid-line twin). A case is refused
when the alignment fails or `findings` (at the given minimum confidence) lists anything.

A recording's noise and reverberation tail are drawn from its sentence's place in
benchmarks/sentences.txt (`case_seed`), so a case is the same whichever ``--skip``/``--limit`` set
runs it; ``--seed`` draws another realization of every case, to see how much of a tally is the
noise's.
"""

from __future__ import annotations

import io
import shutil
import sys
from collections.abc import Iterator

import numpy as np
from natural_speech import clips

from lipsync_core.errors import InputError
from lipsync_core.speech.accuracy import add_noise
from lipsync_core.speech.align import align
from lipsync_core.speech.audio import speech_band, to_mono
from lipsync_core.speech.festival import synthesize
from lipsync_core.speech.normalize import bare_word
from lipsync_core.speech.phoneloop import frame_scores, llr, phone_loop, speech_spanned
from lipsync_core.speech.transcript_checks import all_senone_fit, findings, loud_silence, setting_limit
from lipsync_core.speech.tts import say

KINDS = ("right", "wrong", "truncated", "extra", "substituted", "omitted")
CONDITIONS = ("clean", "snr30", "snr20", "snr10", "reverb", "vorbis")
#: Conditions the benchmarks offer beyond the ROC's default six (``--conditions``): ``tel``, a
#: telephone line (300-3400 Hz at 8 kHz, 8-bit mu-law), the narrow band of voice chat and
#: phone recordings, where the model (trained on 16 kHz speech) hears no fricative above 3.4 kHz.
MORE_CONDITIONS = ("tel",)
THRESHOLDS = (0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7)
ESPEAK_VARIANTS = {"espeak": {}, "espeak 120wpm": {"rate": 120}, "espeak 220wpm": {"rate": 220},
                   "espeak pitch30": {"pitch": 30}, "espeak pitch70": {"pitch": 70}}


def degrade(x: np.ndarray, sr: int, condition: str, seed: int) -> np.ndarray:
    """``x`` (float, mono) under ``condition`` (one of `CONDITIONS`)."""
    if condition.startswith("snr"):
        return add_noise(x, float(condition[3:]), seed)
    if condition == "reverb":
        rng = np.random.default_rng(seed)
        t = np.arange(int(0.5 * sr)) / sr
        ir = rng.standard_normal(t.size) * np.exp(-6.9 * t / 0.5)  # -60 dB at 0.5 s
        ir[0] = 1.0
        from scipy.signal import fftconvolve

        y = fftconvolve(x, ir / np.sqrt(np.sum(ir * ir)))[: len(x)]
        return y / max(1e-9, np.abs(y).max()) * 0.9
    if condition == "tel":
        return telephone(x, sr)
    if condition == "vorbis":
        import soundfile as sf

        buf = io.BytesIO()
        sf.write(buf, x, sr, format="OGG", subtype="VORBIS", compression_level=1.0)
        buf.seek(0)
        return sf.read(buf)[0]
    return x


def telephone(x: np.ndarray, sr: int) -> np.ndarray:
    """``x`` through a telephone line: band-passed to 300-3400 Hz at 8 kHz, stored as 8-bit
    mu-law (G.711's companding) and brought back to ``sr``."""
    import soundfile as sf
    from scipy.signal import butter, resample_poly, sosfiltfilt

    y = sosfiltfilt(butter(4, [300, 3400], btype="band", fs=8000, output="sos"), to_mono(x, sr, 8000))
    buf = io.BytesIO()
    sf.write(buf, y / max(1e-9, np.abs(y).max()) * 0.9, 8000, format="WAV", subtype="ULAW")
    buf.seek(0)
    return resample_poly(sf.read(buf)[0], sr, 8000)


def transcripts(text: str, other: str) -> dict[str, str]:
    """The ROC's transcripts (`KINDS`) of a recording of ``text``; ``other``: another sentence."""
    words = text.split()
    out = {"right": text, "wrong": other, "extra": text.rstrip(".?!") + " right away"}
    if (sub := substituted(text, other)) is not None:
        out["substituted"] = sub
    if len(words) >= 4:
        out["truncated"] = " ".join(words[:-2])
        k = _inner_word(words)
        out["omitted"] = " ".join(words[:k] + words[k + 1:])
    return out


def _inner_word(words: list[str]) -> int:
    """The longest word that neither starts nor ends the line (ties: the one nearest the middle)."""
    return max(range(1, len(words) - 1),
               key=lambda i: (len(bare_word(words[i])), -abs(i - (len(words) - 1) / 2)))


def substituted(text: str, other: str) -> str | None:
    """``text`` with one inner word replaced by a word of ``other`` of about its length: the
    longest word that neither starts nor ends the line (ties: the one nearest the middle), for
    the alphabetic word of ``other`` closest in letters that ``text`` lacks (ties: the first).
    None for a line under three words or when ``other`` has no such word."""
    words = text.split()
    if len(words) < 3:
        return None
    k = _inner_word(words)
    have = {bare_word(w).lower() for w in words}
    pool = [b for w in other.split() if (b := bare_word(w).lower()).replace("'", "").isalpha()
            and b not in have]
    if not pool:
        return None
    old = bare_word(words[k])
    new = min(pool, key=lambda w: abs(len(w) - len(old)))
    return " ".join(words[:k] + [words[k].replace(old, new, 1)] + words[k + 1:])  # punctuation kept


def case_seed(index: int, seed: int = 0) -> int:
    """The noise seed of recording ``index`` (its sentence's in benchmarks/sentences.txt, a
    natural recording's among them) in realization ``seed``. (Until 2026-12-24 it was the
    recording's place in the set run, so a held-out set's noise depended on its ``--skip``.)"""
    return index + 1_000_003 * seed


def voices(texts: list[str], natural: bool = True, first: int = 0,
           held_out: bool = False) -> Iterator[tuple[str, int, np.ndarray, int, str]]:
    """(voice, index, float audio, rate, transcript) for every synthetic recording (``index``:
    its sentence's in the whole list, ``texts`` being that list from ``first`` on) and, with
    ``natural``, every natural one the checks were tuned on (voice "natural"; its index among the
    natural recordings), with ``held_out`` the others too ("natural held out")."""
    for label, kw in ESPEAK_VARIANTS.items():
        for i, text in enumerate(texts, first):
            sp = say(text, **kw)
            yield label, i, sp.audio / 32768.0, sp.sample_rate, text
    if shutil.which("festival"):
        for name in ("slt", "kal"):
            for i, text in enumerate(texts, first):
                audio, sr, _ = synthesize(text, name)
                yield f"festival {name}", i, audio, sr, text
    if not natural:
        return
    try:
        for i, c in enumerate(clips(held_out=None if held_out else False)):
            yield "natural held out" if c.held_out else "natural", i, c.samples, c.rate, c.text
    except OSError as e:
        print(f"natural recordings left out ({e})", file=sys.stderr)


def measure(texts: list[str], natural: bool = True, conditions: tuple[str, ...] = CONDITIONS,
            first: int = 0, seed: int = 0, held_out: bool = False) -> list[dict]:
    """One row per case: voice, condition (of ``conditions``), kind, and what the aligner found
    (``failed``; the lowest word confidence; the threshold-free findings). ``texts``: the
    benchmark's sentences from number ``first`` on; ``seed``: the noise's realization
    (`case_seed`); ``natural``, ``held_out``: as `voices`."""
    rows = []
    by_voice: dict[str, list] = {}
    for v in voices(texts, natural, first, held_out):
        by_voice.setdefault(v[0], []).append(v)
    for label, items in by_voice.items():
        for n, (_, i, x, sr, text) in enumerate(items):
            other = items[(n + 1) % len(items)][4]
            for condition in conditions:
                y = degrade(x, sr, condition, seed=case_seed(i, seed))
                y16, band = speech_band(y, sr)  # once per recording
                loop = phone_loop(y16)  # the checks' free decode, one per recording
                scores = frame_scores(loop)
                for kind, tr in transcripts(text, other).items():
                    row = {"voice": label, "condition": condition, "kind": kind, "failed": False,
                           "index": i, "seed": seed, "transcript": tr,
                           "min_confidence": 1.0, "other": [], "confidence": []}
                    try:
                        # the phones as the checks see them (before the stop refinement,
                        # which decides nothing); the longest speech-loud run in a pause
                        a = align(y, sr, tr, force=True, stops=False)
                        row["loud_pause"] = loud_silence(a.phones, y16)[1]
                        row["confidence"] = a.confidence
                        row["phones"] = [(q.phoneme, round(q.start, 3), round(q.end, 3), q.gop,
                                          q.word_index, *loop_fit(q, scores, loop))
                                         for q in a.phones]
                        row["loop"] = [(q.name, q.start, q.frames, round(q.score, 1)) for q in loop]
                        row["min_confidence"] = min(a.confidence) if a.confidence else 1.0
                        row["other"] = findings(a.phones, y16, 0.0, loop, band)
                        if a.all_senones is not None:
                            row["all_senone_fit"] = all_senone_fit(a.all_senones, loop)
                    except InputError:
                        row["failed"] = True
                    rows.append(row)
            print(f"  {label} {n + 1}/{len(items)}", file=sys.stderr)
    return rows


def loop_fit(p, scores, loop) -> tuple[float | None, int]:
    """A phone's LLR per frame against the free decode and how many of its speech phones it spans."""
    if p.phoneme == "SIL" or p.gop is None:
        return None, 0
    d = llr(p.gop, p.start, p.end, scores)
    return (None if d is None else round(d, 1)), speech_spanned(loop, p.start, p.end)


def passes_up_to(row: dict) -> float:
    """`checks.passes_up_to` of a row: the highest ``--min-confidence`` its words' mean confidence
    and, for a short line, its ``all_senone_fit`` pass (0 where ``other`` refuses it anyway)."""
    if row["failed"] or row["other"]:
        return 0.0
    conf = row["confidence"]
    return setting_limit(float(np.exp(np.mean(np.log(np.maximum(conf, 1e-9))))) if conf else 1.0,
                         row.get("all_senone_fit"))


def refused(row: dict, threshold: float) -> bool:
    """The aligner's verdict at ``min_confidence`` = ``threshold``: ``other`` holds what
    `findings` lists at 0 (everything but the mean-confidence rule and the short-line rule, whose
    ``all_senone_fit`` is judged here at ``threshold``)."""
    return bool(row["failed"] or row["other"]) or passes_up_to(row) < threshold


def print_roc(rows: list[dict], default: float) -> None:
    print("\nTranscript checks: share refused, by transcript kind and --min-confidence (the words' "
          "mean confidence, and its square for a short line scored against every senone; the "
          "other checks as they are) "
          f"(default {default:g}; target: every wrong and truncated one refused, no right one)")
    print(f"{'kind':10} {'cases':>6} " + " ".join(f"{t:>6g}" for t in THRESHOLDS))
    for kind in KINDS:
        sel = [r for r in rows if r["kind"] == kind]
        if not sel:  # lines too short to truncate or substitute (--short)
            continue
        print(f"{kind:10} {len(sel):6d} " + " ".join(
            f"{np.mean([refused(r, t) for r in sel]):6.3f}" for t in THRESHOLDS))
    print(f"\nAt the default {default:g}, by voice and condition (right refused / wrong accepted / "
          "truncated accepted / extra accepted / substituted accepted / omitted accepted):")
    groups = sorted({(r["voice"], r["condition"]) for r in rows})
    for voice, cond in groups:
        sel = [r for r in rows if r["voice"] == voice and r["condition"] == cond]
        cells = []
        for kind in KINDS:
            k = [r for r in sel if r["kind"] == kind]
            bad = sum(refused(r, default) for r in k) if kind == "right" else sum(
                not refused(r, default) for r in k)
            cells.append(f"{bad}/{len(k)}")
        print(f"  {voice:16} {cond:7} " + "  ".join(f"{c:>7}" for c in cells))
