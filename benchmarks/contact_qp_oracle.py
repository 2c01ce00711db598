"""The contact velocity pass's convex program, as a general solver states it.

    minimize    sum_i (v_i - a_i)^2 + cost * sum_k e_k
    subject to  |v[j_k] - v[i_k]| <= b_k + e_k,  e_k >= 0   for each linked pair k (j_k = i_k + 1)
                lo_i <= v_i <= hi_i                           (infinite bounds dropped)

The pass itself solves it exactly by dynamic programming along the chain
(`lipsync_core.methods.chain_dp`); this module is the reference the tests and
`benchmarks/contact_qp.py` hold that solver to: Clarabel's sparse interior point on the program
as written, slacks and all.
"""

from __future__ import annotations

import numpy as np


def solve_general_qp(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray,
                     linked: np.ndarray, cost: float) -> tuple[np.ndarray, np.ndarray]:
    """The program above by Clarabel (x = [v, e]): ``a``, ``lo``, ``hi`` one value per key,
    ``budget`` and ``linked`` one per neighbour pair. Returns ``v`` and the excess ``e``."""
    import clarabel
    from scipy import sparse

    a = np.asarray(a, dtype=float)
    n = len(a)
    pair = np.flatnonzero(linked)
    m = len(pair)
    if m == 0 and not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        return a.copy(), np.zeros(n - 1)
    up, down = np.flatnonzero(np.isfinite(hi)), np.flatnonzero(np.isfinite(lo))
    r = np.arange(m)
    e_col = n + r
    # rows: v[j] - v[i] - e <= b, v[i] - v[j] - e <= b, -e <= 0, v <= hi, -v <= -lo
    rows = np.concatenate([r, r, r, m + r, m + r, m + r, 2 * m + r,
                           3 * m + np.arange(len(up)), 3 * m + len(up) + np.arange(len(down))])
    cols = np.concatenate([pair + 1, pair, e_col, pair, pair + 1, e_col, e_col, up, down])
    vals = np.concatenate([np.ones(m), -np.ones(m), -np.ones(m), np.ones(m), -np.ones(m),
                           -np.ones(m), -np.ones(m), np.ones(len(up)), -np.ones(len(down))])
    A = sparse.csc_matrix((vals, (rows, cols)), shape=(3 * m + len(up) + len(down), n + m))
    b = np.asarray(budget, dtype=float)[pair]
    h = np.concatenate([b, b, np.zeros(m), hi[up], -lo[down]])
    P = sparse.diags(np.concatenate([np.full(n, 2.0), np.zeros(m)]), format="csc")
    q = np.concatenate([-2.0 * a, np.full(m, cost)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    x = np.asarray(clarabel.DefaultSolver(P, q, A, h, [clarabel.NonnegativeConeT(A.shape[0])],
                                          settings).solve().x)
    excess = np.zeros(n - 1)
    excess[pair] = np.maximum(x[n:], 0.0)
    return x[:n], excess
