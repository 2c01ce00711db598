"""The contact velocity pass's convex program, and the two solvers that share it.

    minimize    sum_i (v_i - a_i)^2 + cost * sum_k e_k
    subject to  |v[j_k] - v[i_k]| <= b_k + e_k,  e_k >= 0   for each linked pair k (j_k = i_k + 1)
                lo_i <= v_i <= hi_i                           (infinite bounds dropped)

Every constraint couples at most two neighbouring keys, so once the slacks ``e`` are eliminated
the Newton system of a primal-dual interior point is tridiagonal in ``v``: one banded solve per
step, whatever the number of keys. Many tracks (or windows of tracks) are solved at once by
concatenating them and leaving the pairs between them unlinked.

`solve_contact_qp` picks the solver by size, by measurement (benchmarks/contact_qp.py): a general
sparse interior point (Clarabel) starts faster (1.5 ms at 20 keys against 4.8 ms) but grows by
about 40 us a key, the chain solver by about 13 us a key after a fixed 5 ms (Python's share of
its ~15 iterations, each one tridiagonal factorization shared by the predictor's and the
corrector's solves); they cross between 100 and 200 keys (10,000 keys: 98 against 466 ms).
Tests hold each to the other's optimum.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpttrf, dpttrs

#: Stop when the complementarity gap per constraint and the residuals are below these.
TOL_GAP = 1e-10
TOL_FEAS = 1e-9
MAX_ITER = 60
#: From this many keys on, the chain solver is the faster.
CHAIN_FROM_KEYS = 160
#: Bounds closer than this fix the key at their middle: an interior point needs an interior,
#: so such a key leaves the unknowns (no bound rows, a zero Newton step, a free multiplier).
MIN_WIDTH = 1e-9


def solve_chain_qp(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray,
                   linked: np.ndarray, cost: float) -> tuple[np.ndarray, np.ndarray]:
    """Solve the program above. ``a``, ``lo``, ``hi``: one value per key (n); ``budget``
    (n - 1): the slope budget b of the pair (i, i + 1); ``linked`` (n - 1, bool): which
    neighbour pairs are constrained at all. Returns ``v`` (n) and the excess ``e`` (n - 1, zero
    on unlinked pairs)."""
    a = np.asarray(a, dtype=float)
    n = len(a)
    pair = np.flatnonzero(linked)
    m = len(pair)
    b = np.asarray(budget, dtype=float)[pair]
    lo, hi = np.asarray(lo, dtype=float).copy(), np.asarray(hi, dtype=float).copy()
    fixed = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < MIN_WIDTH)
    at = 0.5 * (lo[fixed] + hi[fixed])
    lo[fixed], hi[fixed] = -np.inf, np.inf
    U, L = np.flatnonzero(np.isfinite(hi)), np.flatnonzero(np.isfinite(lo))
    hU, lL = hi[U], lo[L]

    all_linked = m == n - 1

    def Gx(v, e):  # the constraint rows: (d - e, -d - e, -e, v[U], -v[L])
        d = np.diff(v) if all_linked else (v[1:] - v[:-1])[pair]
        return np.concatenate([d - e, -d - e, -e, v[U], -v[L]])

    def parts(z):  # the rows' blocks: slope up, slope down, excess, upper bounds, lower bounds
        return z[:m], z[m:2 * m], z[2 * m:3 * m], z[3 * m:3 * m + nu], z[3 * m + nu:]

    def GTz(z):
        z1, z2, z3, z4, z5 = parts(z)
        gv = np.zeros(n)
        y = np.zeros(n - 1)
        y[pair] = z1 - z2
        gv[1:] += y
        gv[:-1] -= y
        gv[U] += z4
        gv[L] -= z5
        return gv, -(z1 + z2 + z3)

    nu = len(U)
    h = np.concatenate([b, b, np.zeros(m), hU, -lL])
    N = len(h)
    if N == 0:
        return a.copy(), np.zeros(n - 1)
    # Start at v = a with every slack its row's true slack where that is not tiny, and every
    # product s z equal (a well-centred start: multipliers that put a narrow bound far off the
    # central path make the iterates zig-zag across it).
    v = a.copy()
    v[fixed] = at
    e = np.maximum(np.abs(v[pair + 1] - v[pair]) - b, 0.0) + 1.0
    s = np.maximum(h - Gx(v, e), 1e-2)
    z = (cost / 3.0) / s

    def factor(w):
        """The Newton matrix P + G'WG with e eliminated (its block is diagonal): a tridiagonal
        matrix in v, factored once (LAPACK dpttrf) for the predictor's and corrector's solves."""
        w1, w2, w3, w4, w5 = parts(w)
        hee = w1 + w2 + w3
        c = np.zeros(n - 1)  # per neighbour pair; unlinked pairs couple nothing
        c[pair] = (4.0 * w1 * w2 + w3 * (w1 + w2)) / hee
        diag = np.full(n, 2.0)
        diag[U] += w4
        diag[L] += w5
        diag[:-1] += c
        diag[1:] += c
        off = -c
        off[fixed[:-1] | fixed[1:]] = 0.0
        diag[fixed] = 1.0
        d, du, _ = dpttrf(diag, off)
        return d, du, hee, (w2 - w1) / hee, w2 - w1

    def newton(f, rv, re, rz):
        """Solve [P + G'WG] dx = (rv, re) - G'(rz) for dx with the factors ``f``."""
        d, du, hee, k, w21 = f
        gv, ge = GTz(rz)
        rv, re = rv - gv, re - ge
        y = np.zeros(n - 1)
        y[pair] = k * re  # r_v - H_ve H_ee^-1 r_e, with H_ve = (w2 - w1) u
        rhs = rv
        rhs[1:] -= y
        rhs[:-1] += y
        rhs[fixed] = 0.0
        dv = dpttrs(d, du, rhs)[0]
        dd = np.diff(dv) if all_linked else (dv[1:] - dv[:-1])[pair]
        de = (re - w21 * dd) / hee
        return dv, de

    def step_to_boundary(x, dx):  # the largest step keeping x + step * dx >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.min(np.where(dx < 0, x / -dx, np.inf)))

    # residuals relative to the data's size (primal: the rows' right-hand sides; dual: the
    # linear cost), the gap per constraint absolute; the best iterate is kept, since near the
    # end rounding can stall or undo progress
    p_scale = 1.0 + float(np.max(np.abs(h)))
    d_scale = 1.0 + max(2.0 * float(np.max(np.abs(a))), cost)
    best, best_merit = (v, e), np.inf
    for _ in range(MAX_ITER):
        gv, ge = GTz(z)
        rd_v = 2.0 * (v - a) + gv
        rd_v[fixed] = 0.0  # a fixed key's multiplier takes up whatever remains
        rd_e = cost + ge
        rp = Gx(v, e) + s - h
        mu = float(np.sum(s * z)) / N
        merit = max(float(np.max(np.abs(rp))) / (TOL_FEAS * p_scale),
                    max(float(np.max(np.abs(rd_v))), float(np.max(np.abs(rd_e), initial=0.0)))
                    / (TOL_FEAS * d_scale),
                    mu / TOL_GAP)
        if merit < best_merit:
            best, best_merit = (v, e), merit
        if merit <= 1.0:
            break
        w = np.minimum(np.maximum(z / s, 1e-14), 1e14)
        # predictor (affine) then corrector (Mehrotra): dz = W (G dx + rp) + rc / s
        rc = -s * z
        f = factor(w)
        dv, de = newton(f, -rd_v, -rd_e, w * rp + rc / s)
        dz = w * (Gx(dv, de) + rp) + rc / s
        ds = (rc - s * dz) / z
        alpha = min(1.0, step_to_boundary(s, ds), step_to_boundary(z, dz))
        sigma = (float(np.sum((s + alpha * ds) * (z + alpha * dz))) / N / mu) ** 3
        rc = -s * z + sigma * mu - ds * dz
        dv, de = newton(f, -rd_v, -rd_e, w * rp + rc / s)
        dz = w * (Gx(dv, de) + rp) + rc / s
        ds = (rc - s * dz) / z
        alpha = min(1.0, 0.99 * min(step_to_boundary(s, ds), step_to_boundary(z, dz)))
        v, e, s, z = v + alpha * dv, e + alpha * de, s + alpha * ds, z + alpha * dz
    v, e = best
    excess = np.zeros(n - 1)
    excess[pair] = np.maximum(e, 0.0)
    return v, excess


def solve_general_qp(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray,
                     linked: np.ndarray, cost: float) -> tuple[np.ndarray, np.ndarray]:
    """`solve_chain_qp`'s program by Clarabel's sparse interior point (x = [v, e])."""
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


def solve_contact_qp(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray,
                     linked: np.ndarray, cost: float) -> tuple[np.ndarray, np.ndarray]:
    """The program of `solve_chain_qp` by whichever solver is faster at its size."""
    solver = solve_chain_qp if len(a) >= CHAIN_FROM_KEYS else solve_general_qp
    return solver(a, lo, hi, budget, linked, cost)
