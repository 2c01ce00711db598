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


#: Rounds of the contact pass: each tightens the slope budget of segments whose exact peak
#: speed (with the tangent rule's tangents) still exceeds the limit.
CONTACT_MAX_ROUNDS = 12
#: Cost of one unit of slope excess against squared change of key values: high enough that the
#: limit gives way only where a requirement cannot be met otherwise (an exact L1 penalty).
EXCESS_COST = 1e3


def _qp_keys(v0: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray,
             pairs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """min sum (v - v0)^2 + EXCESS_COST sum e  s.t.  |v[j] - v[i]| <= budget + e, e >= 0 for each
    segment (i, j) of ``pairs`` (default: every neighbour pair), lo <= v <= hi (infinite bounds
    dropped). Clarabel (interior point, sparse). Returns v and e (one per pair)."""
    import clarabel
    from scipy import sparse

    n = len(v0)
    if pairs is None:
        pairs = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    m = len(pairs)
    up, down = np.flatnonzero(np.isfinite(hi)), np.flatnonzero(np.isfinite(lo))
    # one sparse assembly (x = [v, e]): rows v[j] - v[i] - e <= b, v[i] - v[j] - e <= b, -e <= 0,
    # v <= hi where finite, -v <= -lo where finite
    r = np.arange(m)
    e_col = n + r
    rows = np.concatenate([r, r, r, m + r, m + r, m + r, 2 * m + r,
                           3 * m + np.arange(len(up)), 3 * m + len(up) + np.arange(len(down))])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0], e_col, pairs[:, 0], pairs[:, 1], e_col, e_col,
                           up, down])
    vals = np.concatenate([np.ones(m), -np.ones(m), -np.ones(m), np.ones(m), -np.ones(m),
                           -np.ones(m), -np.ones(m), np.ones(len(up)), -np.ones(len(down))])
    A = sparse.csc_matrix((vals, (rows, cols)), shape=(3 * m + len(up) + len(down), n + m))
    b = np.concatenate([budget, budget, np.zeros(m), hi[up], -lo[down]])
    P = sparse.diags(np.concatenate([np.full(n, 2.0), np.zeros(m)]), format="csc")
    q = np.concatenate([-2.0 * v0, np.full(m, EXCESS_COST)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    sol = clarabel.DefaultSolver(P, q, A, b, [clarabel.NonnegativeConeT(A.shape[0])], settings)
    x = np.asarray(sol.solve().x)
    return np.clip(x[:n], lo, hi), np.maximum(x[n:], 0.0)


#: Keys added on each side of a stretch the QP must change, and again each time a window's
#: solution presses on a segment just outside it.
WINDOW_PAD = 2


def _windows(need: np.ndarray, pad: np.ndarray) -> list[tuple[int, int]]:
    """Merged [first, last] key index ranges around the keys in ``need``, each widened by its
    ``pad`` (keys) on either side."""
    n = len(need)
    idx = np.flatnonzero(need)
    out: list[list[int]] = []
    for i in idx:
        a, b = max(0, i - pad[i]), min(n - 1, i + pad[i])
        if out and a <= out[-1][1] + 1:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _qp_windows(v0: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """`_qp_keys` over the whole track, solved on windows: the least-squares change is zero away
    from the segments over budget and the keys out of bounds, so one QP over the windows around
    them (segments inside each window only) gives the same optimum once no window's solution
    presses on the segment that joins it to the unchanged curve (that segment's multiplier is
    then zero, so the KKT conditions of the whole problem hold). Windows that do press grow."""
    n = len(v0)
    tol = 1e-12
    over = np.abs(np.diff(v0)) > budget + tol
    need = (v0 < lo - tol) | (v0 > hi + tol)
    need[:-1] |= over
    need[1:] |= over
    if not need.any():
        return v0.copy(), np.zeros(n - 1)
    pad = np.full(n, WINDOW_PAD)
    while True:
        wins = _windows(need, pad)
        keys = np.concatenate([np.arange(a, b + 1) for a, b in wins])
        seg = np.concatenate([np.arange(a, b) for a, b in wins])   # segment i joins keys i, i+1
        local = np.searchsorted(keys, seg)
        v, e = _qp_keys(v0[keys], lo[keys], hi[keys], budget[seg],
                        np.column_stack([local, local + 1]))
        new = v0.copy()
        new[keys] = v
        pressed = False
        for a, b in wins:
            for i in ((a - 1,) if a > 0 else ()) + ((b,) if b < n - 1 else ()):
                if abs(new[i + 1] - new[i]) > budget[i] + 1e-9:
                    j = a if i == a - 1 else b
                    need[j] = True
                    pad[j] *= 2
                    pressed = True
        if not pressed:
            excess = np.zeros(n - 1)
            excess[seg] = e
            return new, excess


def contact_pass(t: np.ndarray, v: np.ndarray, max_velocity: float, lo: np.ndarray, hi: np.ndarray
                 ) -> tuple[np.ndarray, int, int, list[dict]]:
    """The smallest change of key values (least squares) that keeps every required bound
    (``lo <= v <= hi``; -inf/inf for keys that carry none) and |curve'| <= ``max_velocity``
    elsewhere. Where the two cannot both hold, the requirement wins and the segment is reported.

    A convex program: key values with linear slope budgets per segment, started at 2/3 of the
    limit (a segment between zero-tangent keys peaks at 1.5x its secant) and tightened where the
    exact peak speed of the resulting curve still exceeds the limit. Returns the values, the keys
    changed, the rounds, and the segments over the limit: ``{start, end, peak_velocity, excess}``
    (s, travel/s).
    """
    out = np.asarray(v, dtype=float)
    if not math.isfinite(max_velocity) or len(out) < 2:
        return out.copy(), 0, 0, []
    h = np.diff(t)
    factor = np.full(len(h), 2.0 / 3.0)
    rounds, new = 0, out.copy()
    peak = segment_peak_speed(Curve.from_keys(t, out))
    if not (peak > max_velocity).any() and np.all((out >= lo) & (out <= hi)):
        return out.copy(), 0, 0, []
    excess = np.zeros(len(h))
    while rounds < CONTACT_MAX_ROUNDS:
        rounds += 1
        new, excess = _qp_windows(out, lo, hi, factor * max_velocity * h)
        peak = segment_peak_speed(Curve.from_keys(t, new))
        over = (peak > max_velocity * (1 + 1e-9)) & (excess <= 1e-9)
        if not over.any():
            break
        # a little past the exact ratio: a segment's peak also moves with its neighbours' keys
        factor[over] *= max_velocity / peak[over] * 0.97
    over = peak > max_velocity * (1 + 1e-6)
    spans = [{"start": float(t[i]), "end": float(t[i + 1]), "peak_velocity": float(peak[i]),
              "excess": float(peak[i] - max_velocity)} for i in np.flatnonzero(over)]
    moved = int(np.count_nonzero(np.abs(new - out) > 1e-12))
    return new, moved, rounds, spans
