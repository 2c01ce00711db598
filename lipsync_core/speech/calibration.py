"""A speaker's own ``--min-confidence``, from lines known to be right.

The default (`transcript_checks.MIN_CONFIDENCE`) had to pass every right line of the synthetic voices under
noise, reverberation and a codec, which the acoustic model fits loosely; a studio actor's right
lines fit it far better, so the default lets more of that actor's wrong transcripts through than
a setting made for them would. Someone who has listened to some of a speaker's lines and knows
their transcripts are right can let those lines set it: each line's `Alignment.passes_up_to` is
the setting at which it would start to be refused.

The suggestion is a one-sided normal tolerance bound on those values, taken on the checks' own
scale (LLR per frame, `GOP_SCALE` times the log): the value above which `COVERAGE` of the
speaker's right lines lie, with `CONFIDENCE`, so it widens with fewer lines. Confidence is capped
at 1, which piles a clean voice's values near 0 and understates their spread: the spread is taken
as at least `MIN_SPREAD`. The suggestion never refuses one of the lines it was given, and is not
under the default unless the default refuses some of them (then it says how many).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from lipsync_core.speech.transcript_checks import GOP_SCALE, MIN_CONFIDENCE

#: The share of a speaker's right lines the suggested setting should pass, and the confidence of
#: that (a one-sided normal tolerance bound).
COVERAGE = 0.99
CONFIDENCE = 0.90
#: The fewest known-good lines a suggestion is made from, and the number under which it warns
#: (below 20 the bound is wide: with 6 lines it sits 4.4 spreads under their mean).
MIN_LINES = 5
ENOUGH_LINES = 20
#: The least spread (LLR per frame) taken for a speaker's right lines: the smallest measured within
#: one voice and condition was 2.7 (a natural recording through the codec; benchmarks/calibration.py)
MIN_SPREAD = 3.0


@dataclass(frozen=True)
class Suggestion:
    """What a speaker's known-good lines say: how many, the lowest `passes_up_to`, the tolerance
    bound (all 0-1, as ``--min-confidence``), the suggested setting, and how many of the lines
    the default refuses."""

    lines: int
    lowest: float
    bound: float
    min_confidence: float
    refused_by_default: int


def tolerance_factor(n: int, coverage: float = COVERAGE, confidence: float = CONFIDENCE) -> float:
    """k of the one-sided normal tolerance bound mean - k * sd from ``n`` samples (the noncentral
    t quantile over sqrt(n)): 3.53 for 10 samples at 99% coverage and 90% confidence."""
    from scipy import stats

    return float(stats.nct.ppf(confidence, n - 1, stats.norm.ppf(coverage) * math.sqrt(n)) / math.sqrt(n))


def suggest_min_confidence(limits: Sequence[float], coverage: float = COVERAGE,
                           confidence: float = CONFIDENCE, default: float = MIN_CONFIDENCE) -> Suggestion:
    """The ``--min-confidence`` for a speaker from their known-good lines' `passes_up_to`
    (``limits``, each 0-1). Raises `ValueError` for fewer than `MIN_LINES` lines or a value
    outside (0, 1] (a line other checks refuse whatever the setting says nothing here)."""
    if len(limits) < MIN_LINES:
        raise ValueError(f"{len(limits)} known-good lines; a suggestion needs at least {MIN_LINES}")
    bad = [v for v in limits if not 0.0 < v <= 1.0]
    if bad:
        raise ValueError(f"passes_up_to must be in (0, 1], got {bad[0]!r}")
    llr = [GOP_SCALE * math.log(v) for v in limits]
    mean = sum(llr) / len(llr)
    spread = max(MIN_SPREAD, math.sqrt(sum((v - mean) ** 2 for v in llr) / (len(llr) - 1)))
    bound = math.exp((mean - tolerance_factor(len(llr), coverage, confidence) * spread) / GOP_SCALE)
    lowest = min(limits)
    refused = sum(v < default for v in limits)
    setting = min(bound, lowest) if refused else max(default, min(bound, lowest))
    return Suggestion(len(limits), lowest, bound, hundredths(setting), refused)


def hundredths(value: float) -> float:
    """``value`` rounded down to two decimals, as settings are written and shown: rounded up, a
    suggestion could refuse the line it rests on."""
    return math.floor(value * 100 + 1e-9) / 100
