"""Alignment of recordings in other languages by DTW against espeak-ng (`lipsync align --lang`),
measured where both sides' phone times are known, and where they are not.

    .venv/bin/python benchmarks/dtw_alignment.py [--no-english] [--telephone]

1. Ten languages (benchmarks/languages.toml, two sentences each): the "recording" is espeak-ng
   in another voice variant and speed (+m3 at 130 words/min, +f2 at 190) with noise at 30 dB
   SNR, its own phone onsets the truth; aligned against espeak-ng's default voice at 160. Per
   language: onset error (mean, 95th percentile), and how often each transcript is refused at
   the defaults: the right one, the other sentence, and the right one under a wrong --lang.
2. English across synthesizer families: Festival's slt (HTS) and kal (diphone) against
   espeak-ng, truth Festival's segments, 10 sentences of benchmarks/sentences.txt; the peer is
   pocketsphinx (`lipsync align`, which English keeps) on the same audio.
3. Natural English: the five LibriVox sentences of pocketsphinx's test data (`make
   natural-speech`), no phone truth: DTW's onsets against pocketsphinx's, and the refusals.

Same-engine pairs flatter DTW (the two sides share a synthesizer); 2 and 3 say what a voice
unlike espeak's costs. With ``--telephone`` the ten languages' recordings also go through a
telephone line (`confidence.telephone`: 300-3400 Hz at 8 kHz, mu-law) after the noise.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from natural_speech import librivox

from lipsync_core.errors import InputError
from lipsync_core.speech.accuracy import add_noise, match_phones
from lipsync_core.speech.align import align
from lipsync_core.speech.audio import to_mono
from lipsync_core.speech.dtw import align_dtw
from lipsync_core.speech.tts import say

HERE = Path(__file__).resolve().parent
VARIANTS = (("+m3", 130), ("+f2", 190))


def onsets(tags) -> list:
    return [t for t in tags.tags if t.viseme != "sil"]


def onset_errors(truth, hyp) -> np.ndarray:
    """ms between matched phones' onsets (phones matched by label, in order)."""
    t, h = onsets(truth), onsets(hyp)
    pairs = match_phones([x.phoneme for x in t], [x.phoneme for x in h])
    return np.array([abs(t[i].time - h[j].time) * 1000 for i, j in pairs])


def refused(audio, sr, text, lang) -> bool:
    try:
        align_dtw(audio, sr, text, lang)
        return False
    except InputError:
        return True


def languages(telephone: bool = False) -> list[tuple]:
    rows = []
    table = tomllib.loads((HERE / "languages.toml").read_text(encoding="utf-8"))
    names = sorted(table)
    for k, lang in enumerate(names):
        errs, counts, ratios = [], {"right": 0, "wrong": 0, "lang": 0, "n": 0}, []
        t0, speech = time.perf_counter(), 0.0
        for s, text in enumerate(table[lang]):
            other = table[lang][1 - s]
            for variant, rate in VARIANTS:
                rec = say(text, voice=lang + variant, rate=rate)
                audio = add_noise(rec.audio / 32768.0, 30.0)
                if telephone:
                    audio = telephone(audio, rec.sample_rate)
                a = align_dtw(audio, rec.sample_rate, text, lang, force=True)
                speech += len(audio) / rec.sample_rate
                errs.append(onset_errors(rec.tags, a.tags))
                ratios.append(a.ratio)
                counts["n"] += 1
                counts["right"] += refused(audio, rec.sample_rate, text, lang)
                counts["wrong"] += refused(audio, rec.sample_rate, other, lang)
                counts["lang"] += refused(audio, rec.sample_rate, text, names[(k + 1) % len(names)])
        e = np.concatenate(errs)
        rows.append((lang, len(e), e.mean(), np.percentile(e, 95), max(ratios), counts,
                     (time.perf_counter() - t0) / speech / 4))  # 4 alignments per recording
    return rows


def english() -> list[tuple]:
    sentences = [s for s in (HERE / "sentences.txt").read_text().splitlines() if s.strip()][:10]
    rows = []
    for voice in ("slt", "kal"):
        d, p, right, wrong = [], [], 0, 0
        for i, text in enumerate(sentences):
            rec = say(text, voice=voice, engine="festival")
            audio = add_noise(rec.audio / 32768.0, 30.0)
            a = align_dtw(audio, rec.sample_rate, text, "en-us", force=True)
            d.append(onset_errors(rec.tags, a.tags))
            p.append(onset_errors(rec.tags, align(audio, rec.sample_rate, text, force=True).tags))
            right += refused(audio, rec.sample_rate, text, "en-us")
            wrong += refused(audio, rec.sample_rate, sentences[(i + 1) % len(sentences)], "en-us")
        d, p = np.concatenate(d), np.concatenate(p)
        rows.append((voice, d.mean(), np.percentile(d, 95), p.mean(), np.percentile(p, 95), right, wrong,
                     len(sentences)))
    return rows


def natural() -> tuple | None:
    files = librivox()
    if not files:
        return None
    texts = [c.text.lower() for c in files]
    agree, right, wrong = [], 0, 0
    for i, (c, text) in enumerate(zip(files, texts, strict=True)):
        x = to_mono(c.samples, c.rate)
        ps = align(x, 16000, text, force=True).tags
        agree.append(onset_errors(ps, align_dtw(x, 16000, text, "en-us", force=True).tags))
        right += refused(x, 16000, text, "en-us")
        wrong += refused(x, 16000, texts[(i + 1) % len(texts)], "en-us")
    a = np.concatenate(agree)
    return a.mean(), np.median(a), np.percentile(a, 95), right, wrong, len(files)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-english", action="store_true", help="only the ten languages")
    ap.add_argument("--telephone", action="store_true",
                    help="the ten languages' recordings through a telephone line too")
    args = ap.parse_args()
    print("| language | phones | onset error mean ms | p95 ms | worst right ratio | right refused | "
          "other sentence refused | wrong --lang refused | RTF per alignment |")
    print("|---|---|---|---|---|---|---|---|---|")
    for lang, n, mean, p95, worst, c, rtf in languages(args.telephone):
        print(f"| {lang} | {n} | {mean:.1f} | {p95:.1f} | {worst:.2f} | {c['right']}/{c['n']} | "
              f"{c['wrong']}/{c['n']} | {c['lang']}/{c['n']} | {rtf:.3f} |")
    if args.no_english:
        return 0
    print("\n| Festival voice vs espeak-ng | DTW mean ms | DTW p95 ms | pocketsphinx mean ms | "
          "pocketsphinx p95 ms | right refused | other sentence refused |")
    print("|---|---|---|---|---|---|---|")
    for voice, dm, dp, pm, pp, right, wrong, n in english():
        print(f"| {voice} | {dm:.1f} | {dp:.1f} | {pm:.1f} | {pp:.1f} | {right}/{n} | {wrong}/{n} |")
    nat = natural()
    if nat is None:
        print("\n(natural recordings not fetched: `make natural-speech`)")
    else:
        mean, med, p95, right, wrong, n = nat
        print(f"\nNatural English (LibriVox, {n} sentences): DTW onsets against pocketsphinx's: mean "
              f"{mean:.1f} ms, median {med:.1f}, p95 {p95:.1f}; right transcript refused {right}/{n}, "
              f"another sentence refused {wrong}/{n}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
