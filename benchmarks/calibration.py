"""Does a speaker's own ``--min-confidence`` (`lipsync_core.speech.calibration`, `lipsync batch
--calibrate`) beat the default? Cross-validated on the transcript checks' ROC rows.

Each voice and condition of the rows stands for one speaker in one recording set-up. Its lines
are split in two by text (even and odd index): the right lines of one half set the suggestion,
which then judges every transcript of the other half (right, wrong, truncated, ...), and the
halves swap. The table counts, over both halves, right lines refused and the other kinds
accepted, at the default and at each speaker's suggestion, so the peer is the default on the same
cases. The rows come from the alignment benchmark (`--json`), for instance:

    .venv/bin/python benchmarks/alignment.py --roc --short --no-peer --json short.json
    .venv/bin/python benchmarks/alignment.py --roc --natural --no-peer --json natural.json
    .venv/bin/python benchmarks/calibration.py short.json natural.json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from confidence import KINDS, passes_up_to, refused  # noqa: E402

from lipsync_core.speech.calibration import MIN_LINES, suggest_min_confidence  # noqa: E402
from lipsync_core.speech.transcript_checks import MIN_CONFIDENCE  # noqa: E402


def cross_validate(rows: list[dict], default: float = MIN_CONFIDENCE) -> tuple[dict, list[float]]:
    """Counts by (group, setting, kind) over both halves, setting "default" or "calibrated" (and
    "cases"), with group "natural held out" apart from the rest; and every suggestion made."""
    by_speaker: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        by_speaker[(r["voice"], r["condition"])].append(r)
    counts: dict = defaultdict(int)
    suggestions = []
    for (voice, _), group in sorted(by_speaker.items()):
        part = "held out" if "held out" in voice else "tuning"
        for half in (0, 1):
            known = [passes_up_to(r) for r in group if r["kind"] == "right" and r["index"] % 2 == half]
            known = [v for v in known if v > 0]  # refused by other checks: no say in the setting
            if len(known) < MIN_LINES:
                continue
            setting = suggest_min_confidence(known, default=default).min_confidence
            suggestions.append(setting)
            for r in group:
                if r["index"] % 2 == half:
                    continue
                counts[(part, "cases", r["kind"])] += 1
                for name, t in (("default", default), ("calibrated", setting)):
                    no = refused(r, t)
                    counts[(part, name, r["kind"])] += no if r["kind"] == "right" else not no
    return counts, suggestions


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="+", help="JSON rows from benchmarks/alignment.py --roc --json")
    args = ap.parse_args(argv)
    print(f"Per-speaker --min-confidence against the default {MIN_CONFIDENCE:g}, cross-validated "
          "by halves of each voice and condition (right: refused; other kinds: accepted)")
    print(f"{'rows':22} {'speakers':10} {'kind':12} {'cases':>6} {'default':>8} {'calibrated':>10}")
    for path in args.rows:
        rows = json.loads(Path(path).read_text(encoding="utf-8"))
        counts, suggestions = cross_validate(rows)
        for part in ("tuning", "held out"):
            for kind in KINDS:
                n = counts.get((part, "cases", kind), 0)
                if n:
                    print(f"{Path(path).name[:22]:22} {part:10} {kind:12} {n:6d} "
                          f"{counts[(part, 'default', kind)]:8d} {counts[(part, 'calibrated', kind)]:10d}")
        if suggestions:
            q = np.percentile(suggestions, [0, 50, 100])
            print(f"{'':22} suggestions: {len(suggestions)}, lowest {q[0]:.2f}, median {q[1]:.2f}, "
                  f"highest {q[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
