"""The expressive layer measured: pitch trackers compared, analysis speed, the solver's time with
the layer on, and what the layer does on real speech.

    .venv/bin/python benchmarks/prosody.py [--quick]

1. Pitch trackers on harmonic signals of known F0 contour (declination, accents, a vibrato;
   voiced and unvoiced stretches; two speakers an octave apart in range; white noise at 30 and
   10 dB SNR), 10 s each: voiced frames found, unvoiced frames called voiced, octave-type
   errors (> 20% off), median error in cents, real-time factor. Praat's autocorrelation
   (praat-parselmouth, the kit's choice) against WORLD's harvest and dio + stonemask (pyworld).
2. The solver with the layer on against off (constraint, velocity off and contact 5/s) on the
   synthetic phone timing of benchmarks/solver.py, 10 s and 1 h of speech; the layer's time
   excludes the audio analysis (timed in 1).
3. The layer on espeak-ng and Festival speech and on natural recordings (LibriVox): blinks per
   minute and their duration, head range, nods against accents, jaw against loudness (within
   each vowel, and the opening the layer added against the solve without it).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.signal import lfilter  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from natural_speech import librivox  # noqa: E402
from quality import speak  # noqa: E402
from sentences import sentences  # noqa: E402
from solver import best_time, synthetic_phones, to_tags  # noqa: E402

from lipsync_core import jit  # noqa: E402
from lipsync_core.expressive import animate_expressive  # noqa: E402
from lipsync_core.expressive.measures import expression_metrics  # noqa: E402
from lipsync_core.expressive.prosody import analyse, nuclei  # noqa: E402
from lipsync_core.methods import SolverOptions, animate  # noqa: E402
from lipsync_core.speech.align import align_file, tags_from_phones  # noqa: E402
from lipsync_core.speech.audio import to_mono  # noqa: E402

SR = 16000


def harmonic_signal(seed: int, seconds: float = 10.0, snr: float = 30.0):
    """A glottal pulse train through three formants with a known F0 contour, voiced and
    unvoiced stretches, and white noise: (x, t, f0, voiced)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * SR)
    t = np.arange(n) / SR
    f0 = (180 - 40 * t / seconds + 25 * np.sin(2 * np.pi * 0.7 * t + rng.uniform(0, 6))
          + 10 * np.sin(2 * np.pi * 3.1 * t))
    if seed % 2:
        f0 = f0 * 0.6  # a lower voice
    voiced = np.sin(2 * np.pi * 1.3 * t + rng.uniform(0, 6)) > -0.3
    phase = np.cumsum(f0 / SR)
    x = (np.diff(np.floor(phase), prepend=0) > 0).astype(float) * voiced
    x = lfilter([1], [1, -0.97], x)
    for f, bw in ((600 + 200 * rng.random(), 80), (1500, 120), (2600, 160)):
        r = np.exp(-np.pi * bw / SR)
        th = 2 * np.pi * f / SR
        x = lfilter([1 - r], [1, -2 * r * np.cos(th), r * r], x)
    x /= np.abs(x).max()
    power = np.mean(x[voiced] ** 2)
    return x + rng.normal(0, 1, n) * np.sqrt(power / 10 ** (snr / 10)), t, f0, voiced


def score(times, est, t, f0, voiced) -> dict:
    ref = np.interp(times, t, f0)
    v = np.interp(times, t, voiced.astype(float))
    on, off = v > 0.99, v < 0.01
    found = on & (est > 0)
    ratio = est[found] / ref[found]
    gross = np.abs(ratio - 1) > 0.2
    cents = 1200 * np.abs(np.log2(ratio[~gross]))
    return {"voiced found": np.mean(est[on] > 0), "unvoiced called voiced": np.mean(est[off] > 0),
            "gross errors": np.mean(gross), "median cents": float(np.median(cents))}


def trackers() -> dict:
    out = {}

    def praat(x):
        p = analyse(x, SR)
        return p.times, np.nan_to_num(p.pitch)

    out["Praat autocorrelation (parselmouth; the kit's)"] = praat
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import pyworld
    except ImportError:
        print("pyworld not installed: WORLD rows left out (pip install pyworld)", file=sys.stderr)
        return out

    def harvest(x):
        f0, tt = pyworld.harvest(x, SR, f0_floor=60, f0_ceil=500, frame_period=10)
        return tt, f0

    def dio(x):
        f0, tt = pyworld.dio(x, SR, f0_floor=60, f0_ceil=500, frame_period=10)
        return tt, pyworld.stonemask(x, f0, tt, SR)

    out["WORLD harvest (pyworld)"] = harvest
    out["WORLD dio + stonemask (pyworld)"] = dio
    return out


def pitch_table(signals: int) -> None:
    print("| tracker | SNR dB | voiced found | unvoiced called voiced | gross errors | "
          "median error (cents) | RTF |")
    print("|---|---|---|---|---|---|---|")
    analyse(np.zeros(SR), SR)  # import parselmouth before timing
    for snr in (30.0, 10.0):
        data = [harmonic_signal(s, snr=snr) for s in range(signals)]
        for name, fn in trackers().items():
            rows, spent = [], 0.0
            for x, t, f0, v in data:
                t0 = time.perf_counter()
                times, est = fn(x)
                spent += time.perf_counter() - t0
                rows.append(score(times, est, t, f0, v))
            agg = {k: np.mean([r[k] for r in rows]) for k in rows[0]}
            print(f"| {name} | {snr:.0f} | {agg['voiced found']:.3f} | "
                  f"{agg['unvoiced called voiced']:.3f} | {agg['gross errors']:.3f} | "
                  f"{agg['median cents']:.1f} | {spent / (10.0 * len(data)):.4f} |")


def layer_table(lengths) -> None:
    print("\n| speech | tags | constraint off (ms) | + layer (ms) | ratio | contact 5/s (ms) | "
          "+ layer (ms) | ratio |")
    print("|---|---|---|---|---|---|---|---|")

    jit.preload()
    for label, seconds in lengths:
        tags = to_tags(synthetic_phones(seconds))
        budget = 1.0 if seconds <= 600 else 0.0
        cells = [label, str(len(tags.tags))]
        for opts in (SolverOptions(), SolverOptions(max_velocity=5.0)):
            plain = best_time(lambda o=opts, t=tags: animate(t, "constraint", options=o), budget)
            layer = best_time(lambda o=opts, t=tags: animate_expressive(t, options=o), budget)
            cells += [f"{plain * 1e3:.1f}", f"{layer * 1e3:.1f}", f"{layer / plain:.2f}x"]
        print("| " + " | ".join(cells) + " |")
        sys.stderr.write(f"  layer timing {label}: done\n")


def _speech_row(label: str, n: int, audio: np.ndarray, tags) -> str:
    dur = len(audio) / SR
    t0 = time.perf_counter()
    pr = analyse(audio, SR)
    rtf = (time.perf_counter() - t0) / dur
    nuc = nuclei(tags, pr)
    clip = animate_expressive(tags, audio=audio, sample_rate=SR, seed=1)
    m = expression_metrics(clip, nuc, tags, base=animate(tags, "constraint"))
    b = m["blinks"]

    def r(key):
        return "-" if m.get(key) is None else f"{m[key]:.2f}"

    return (f"| {label} | {n} | {dur:.1f} | {rtf:.4f} | {b['per_minute']:.1f} | "
            f"{b['mean_duration'] or 0:.3f} | {m['head_range']['head_pitch']:.1f} | "
            f"{r('nod_accent_r')} | {r('jaw_loudness_r')} | {r('jaw_change_loudness_r')} |")


def speech_table(limit: int) -> None:
    """The layer (natural style) on synthetic voices, tags from each synthesizer's own times,
    and on the natural recordings `make natural-speech` fetches (LibriVox, read English; tags
    from our forced alignment), one row each."""
    print("\n| voice | sentences | speech (s) | analysis RTF | blinks/min | blink s | head pitch "
          "range (deg) | nod vs accent r | jaw vs loudness r | layer's jaw vs loudness r |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for voice in ("espeak", "slt", "kal"):
        text = " ".join(sentences()[:limit])
        try:
            audio, truth = speak(text, voice)
        except Exception as e:  # noqa: BLE001 - a voice missing here is reported, not fatal
            print(f"| {voice} | - | - | - | - | - | - | - | - | - |  ({e})")
            continue
        tags = tags_from_phones(truth, max(len(audio) / SR, truth[-1].end))
        print(_speech_row(voice, limit, audio, tags))
    for c in librivox():
        tags = align_file(c.path, c.text, None, None, force=True).tags
        print(_speech_row(f"natural {c.name[-4:]}", 1, to_mono(c.samples, c.rate, SR), tags))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer signals, no 1 h line")
    args = ap.parse_args()
    pitch_table(2 if args.quick else 4)
    layer_table([("10 s", 10), ("1 min", 60)] + ([] if args.quick else [("1 h", 3600)]))
    speech_table(6 if args.quick else 20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
