"""Max articulator velocity passes: the paper's (Fig. 5) and a strict one.

Both act on a track's key values and shrink them toward neutral (0), the paper's way of turning
over-articulation into softer motion; times never move. Tangents are re-derived afterwards with
the curve's tangent rule.
"""

from __future__ import annotations

import math

import numpy as np

from lipsync_core.curves import Curve, segment_peak_speed

#: Sweeps of the strict pass before it falls back to one uniform scale of the whole track.
STRICT_MAX_SWEEPS = 64


def paper_pass(t: np.ndarray, v: np.ndarray, max_velocity: float) -> tuple[np.ndarray, int]:
    """The paper's Fig. 5, exactly: walk successive key pairs once; where the slope between
    them exceeds ``max_velocity``, scale both values by ``max_velocity / |slope|``.

    A key scaled as the right end of one pair is the left end of the next, as in the paper, and a
    pair already passed is not revisited. Returns the new values and how many keys changed.
    """
    out = np.array(v, dtype=float)
    if not math.isfinite(max_velocity) or len(out) < 2:
        return out, 0
    tl = t.tolist()
    vl = out.tolist()
    for i in range(1, len(vl)):
        slope = (vl[i] - vl[i - 1]) / (tl[i] - tl[i - 1])
        if abs(slope) > max_velocity:
            correction = max_velocity / abs(slope)
            vl[i - 1] *= correction
            vl[i] *= correction
    new = np.array(vl)
    return new, int(np.count_nonzero(new != out))


def strict_pass(t: np.ndarray, v: np.ndarray, max_velocity: float
                ) -> tuple[np.ndarray, int, int]:
    """Shrink key values until |curve'(t)| <= ``max_velocity`` everywhere on the final curve.

    Each sweep finds every segment whose exact peak speed (with the tangent rule's tangents)
    exceeds the limit and scales its two keys toward 0 by ``limit / peak`` (a key between two
    such segments takes the smaller factor). If ``STRICT_MAX_SWEEPS`` sweeps do not settle it,
    the whole track is scaled once by ``limit / peak``: the tangent rule is positively
    homogeneous, so that scale bounds the speed exactly. Returns values, keys changed, sweeps.
    """
    out = np.array(v, dtype=float)
    if not math.isfinite(max_velocity) or len(out) < 2:
        return out, 0, 0
    limit = max_velocity * (1.0 - 1e-9)  # a hair of margin against rounding
    sweeps = 0
    while True:
        peak = segment_peak_speed(Curve.from_keys(t, out))
        bad = peak > max_velocity
        if not bad.any():
            break
        if sweeps >= STRICT_MAX_SWEEPS:
            out *= limit / peak.max()
            sweeps += 1
            break
        factor = np.ones(len(out))
        f = np.where(bad, limit / np.where(bad, peak, 1.0), 1.0)
        factor[:-1] = np.minimum(factor[:-1], f)
        factor[1:] = np.minimum(factor[1:], f)
        out *= factor
        sweeps += 1
    return out, int(np.count_nonzero(out != np.asarray(v, dtype=float))), sweeps
