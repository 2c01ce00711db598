"""Checks against the paper: p from a reported r and n, and its published figures.

For r = .541 with n = 30 the paper reports p = .004, which does not follow from r and n (that
gives about .002): we reproduce the calculation, not the printed value.
"""

from __future__ import annotations

import math

from scipy import stats

#: Correlations of the paper's section V-B with its printed p (n = 30).
PAPER_CORRELATIONS = [
    ("overall.baseline", "overall.constraint", 0.541, 0.004),
    ("sync.baseline", "sync.constraint", 0.768, 0.000001),
    ("vrux.presence", "overall.constraint", 0.571, 0.001),
    ("vrux.presence", "overall.baseline", 0.246, 0.191),
    ("vrux.emotion", "overall.constraint", 0.467, 0.009),
    ("vrux.emotion", "overall.baseline", 0.256, 0.172),
    ("vrux.immersion", "vrux.flow", 0.580, 0.001),
    ("vrux.presence", "vrux.flow", 0.436, 0.016),
    ("vrux.presence", "vrux.immersion", 0.413, 0.023),
]

#: The paper's Fig. 8 aspect means (percent) and its overall ratings.
PAPER_ASPECT_MEANS = {
    "baseline": {"natural": 55.56, "robotic": 45.74, "artificial": 47.96, "immersion_breaking": 39.63,
                 "quality": 60.37, "sync": 71.67, "matching": 65.74},
    "constraint": {"natural": 70.19, "robotic": 27.22, "artificial": 35.56, "immersion_breaking": 23.70,
                   "quality": 75.37, "sync": 76.67, "matching": 76.48},
}
PAPER_OVERALL = {"baseline": 60.00, "constraint": 73.17}


def p_from_r(r: float, n: int) -> float:
    """Two-tailed p of Pearson's r with n pairs (t = r sqrt((n - 2) / (1 - r^2)), df = n - 2)."""
    if abs(r) >= 1:
        return 0.0
    t = r * math.sqrt((n - 2) / (1 - r * r))
    return float(2 * stats.t.sf(abs(t), n - 2))


def paper_checks(n: int = 30) -> list[dict]:
    """Each reported correlation with the p its r and n imply, and whether the print agrees
    (to the precision the paper printed)."""
    out = []
    for x, y, r, printed in PAPER_CORRELATIONS:
        p = p_from_r(r, n)
        digits = max(3, -int(math.floor(math.log10(printed))) if printed > 0 else 3)
        agrees = round(p, digits) == round(printed, digits) or abs(p - printed) < 0.0015
        out.append({"x": x, "y": y, "r": r, "n": n, "p_printed": printed, "p_recomputed": p,
                    "agrees": bool(agrees)})
    return out
