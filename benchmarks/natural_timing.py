"""Alignment timing on natural human recordings against phone labels made by others: CMU ARCTIC's
a0009 (its distributed labels, themselves an automatic alignment) and "The north wind and the sun"
(parselmouth's test TextGrid, IPA), from `benchmarks/natural_speech.py`. Each under the ROC's
conditions (`confidence.CONDITIONS`); phones matched by edit distance on ARPAbet, as for the
synthetic voices. Rhubarb Lip Sync 1.13 (pocketSphinx recognizer, with the dialog text) gets the
same audio for the P/B/M column.

    .venv/bin/python benchmarks/alignment.py --natural [--no-peer]
"""

from __future__ import annotations

import sys

import numpy as np
from confidence import case_seed, degrade
from natural_speech import clips, reference_phones
from scratch import scratch_dir

from lipsync_core.errors import InputError
from lipsync_core.speech.accuracy import bilabial_hits, match_phones, viseme_intervals
from lipsync_core.speech.align import align
from lipsync_core.speech.audio import write_wav
from lipsync_core.speech.tts import Phone


def timing_rows(conditions: tuple[str, ...], rhubarb=None) -> list[dict]:
    """One row per (recording, condition): phones matched, onset errors (s), P/B/M midpoints in
    our PP tags and (``rhubarb``: a callable (wav, text, tmp) -> closed intervals) in Rhubarb's A."""

    tmp = scratch_dir("lipsync-natural-")
    rows = []
    for index, c in enumerate(clips()):
        if c.reference is None:
            continue
        truth = [Phone(ph, a, b, None) for ph, a, b in reference_phones(c.reference)]
        for condition in conditions:
            x = degrade(c.samples, c.rate, condition, seed=case_seed(index))
            row = {"name": c.name, "condition": condition, "truth": len(truth), "matched": 0,
                   "errors": [], "ours": (0, 0), "theirs": None, "failed": None}
            try:
                a = align(x, c.rate, c.text, source=c.name)
                hyp = [p for p in a.phones if p.phoneme != "SIL"]
                pairs = match_phones([p.phoneme for p in truth], [p.phoneme for p in hyp])
                row["matched"] = len(pairs)
                row["errors"] = [abs(hyp[j].start - truth[i].start) for i, j in pairs]
                row["ours"] = bilabial_hits(truth, viseme_intervals(a.tags, "PP"))
            except InputError as e:
                row["failed"] = e.message
            if rhubarb is not None:
                wav = tmp / f"{c.name}-{condition}.wav"
                write_wav(wav, x, c.rate)
                row["theirs"] = bilabial_hits(truth, rhubarb(wav, c.text, tmp))
            rows.append(row)
            print(f"  natural timing {c.name} {condition}", file=sys.stderr)
    return rows


def print_timing(rows: list[dict]) -> None:
    print("\nNatural recordings against others' phone labels (onset error of matched phones; "
          "P/B/M: true bilabials whose midpoint lies in a PP tag / Rhubarb's closed A cue)")
    print(f"{'recording':13} {'condition':9} {'phones':>9} {'mean ms':>7} {'p95 ms':>6} "
          f"{'P/B/M in PP':>11} {'Rhubarb A':>9}")
    for r in rows:
        e = np.asarray(r["errors"]) * 1000
        ours = f"{r['ours'][0]}/{r['ours'][1]}"
        theirs = "-" if r["theirs"] is None else f"{r['theirs'][0]}/{r['theirs'][1]}"
        if r["failed"]:
            print(f"{r['name']:13} {r['condition']:9} refused: {r['failed'][:60]}")
            continue
        print(f"{r['name']:13} {r['condition']:9} {r['matched']:4d}/{r['truth']:<4d} "
              f"{e.mean():7.1f} {np.percentile(e, 95):6.1f} {ours:>11} {theirs:>9}")
    errs = np.concatenate([np.asarray(r["errors"]) for r in rows if r["errors"]] or [np.zeros(0)])
    if errs.size:
        print(f"{'all':13} {'':9} {errs.size:9d} {errs.mean() * 1000:7.1f} "
              f"{np.percentile(errs, 95) * 1000:6.1f}")
