"""Where the aligner puts a stop's release (the burst its stop refinement finds) against
espeak-ng's own release events (espeak-ng reports a stop at its release).

    .venv/bin/python benchmarks/stop_release.py [--limit 25]

Per stop phoneme and over all: how many releases were found, and the found release less the
true one (ms: median, p10, p90), on the tuning sentences of benchmarks/sentences.txt.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from sentences import sentences

from lipsync_core.errors import InputError
from lipsync_core.speech.align import align
from lipsync_core.speech.espeak import synthesize
from lipsync_core.speech.phonemes import espeak_to_arpabet
from lipsync_core.speech.tts import _timed

STOPS = ("P", "B", "T", "D", "K", "G")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=25, help="the first N sentences")
    args = ap.parse_args()
    diffs: dict[str, list[float]] = {p: [] for p in STOPS}
    found = total = 0
    for text in sentences()[: args.limit]:
        syn = synthesize(text, "en-us", 160, 50)
        truth = [(arpa[0], start) for ev, start, _ in _timed(syn)
                 if (arpa := espeak_to_arpabet(ev.mnemonic)) and arpa[0] in STOPS]
        try:
            phones = align(syn.audio / 32768.0, syn.sample_rate, text).phones
        except InputError:
            continue
        for p in phones:
            if p.phoneme not in STOPS:
                continue
            total += 1
            if p.release is None:
                continue
            near = [r for ph, r in truth if ph == p.phoneme and abs(r - p.release) < 0.08]
            if near:
                found += 1
                diffs[p.phoneme].append(1000 * (p.release - min(near, key=lambda r: abs(r - p.release))))
    print(f"{'stop':6} {'found':>6} {'median ms':>10} {'p10 ms':>8} {'p90 ms':>8}")
    for name, d in [*diffs.items(), ("all", [x for v in diffs.values() for x in v])]:
        if d:
            print(f"{name:6} {len(d):6d} {np.median(d):10.1f} {np.percentile(d, 10):8.1f} "
                  f"{np.percentile(d, 90):8.1f}")
    print(f"{found} of {total} aligned stops have a release matched to espeak-ng's")
    return 0


if __name__ == "__main__":
    sys.exit(main())
