"""The contact velocity pass's program solved exactly by dynamic programming along the chain.

    minimize    sum_i (v_i - a_i)^2 + cost * sum_k max(0, |v[k+1] - v[k]| - b_k)   (linked k)
    subject to  lo_i <= v_i <= hi_i

(the program of `benchmarks/contact_qp_oracle.py` with its slacks e_k = max(0, |dv| - b_k)
eliminated). Every term couples at most two neighbours, so the minimum over v_1..v_i as a
function of v_i (the message M_i) is one convex function of one variable, passed forward:

    M_i(x) = (x - a_i)^2 + [lo_i <= x <= hi_i] + min_y (M_{i-1}(y) + g(x - y)),
    g(d) = cost * max(0, |d| - b).

The messages are kept as the graph of their derivative, a monotone polyline (knots). Adding the
quadratic adds 2 (x - a_i) to every knot; the bounds cut the graph and stand walls at lo and hi;
the minimum over y (an infimal convolution with g) splits the graph where it crosses zero, moves
the falling half left by b and the rising half right by b, and caps it at -cost and +cost (where
paying the penalty is cheaper than moving further). The optimum is then read backwards: the
last key at its message's zero, each earlier key at the point of its own message that is best
given its right neighbour. Linear in the keys (each key adds at most four knots, and knots
leave as the bounds cut them), exact up to rounding, no iterations and no tolerances.

One kernel, run compiled by numba or as Python (`lipsync_core.jit`); the tests hold the two to
each other.
"""

from __future__ import annotations

import numpy as np

from lipsync_core.jit import compiled as compile_kernel
from lipsync_core.jit import use_compiled

#: Height of the walls the bounds stand in the derivative's graph: beyond any cost.
_WALL = 1e30


def _solve(a, lo, hi, budget, linked, cost, X, S, MX, MS, x0, xlo, xhi, v):
    """The forward pass and the read-back, into ``v``. The buffers (X, S, MX, MS: 6 n + 8, as
    a message has at most the knots of the last plus the two walls' and four new ones;
    x0, xlo, xhi, v: n) are numpy arrays when compiled and lists when run as Python, which
    indexes lists several times faster than arrays. (One function, no helpers: numba compiles
    it whole, and Python must not call into compiled code.) A graph's knots are few, so scans
    beat bisection."""
    n = len(a)
    K = 0  # K == 0: H' is zero everywhere (the first key of a chain)
    for i in range(n):
        ai, li, ui = a[i], lo[i], hi[i]
        # M_i' = H' + 2 (x - a_i) on [lo_i, hi_i], walls outside; H' just right of lo, left of hi
        if K == 0:
            right, left = 0.0, 0.0
        else:
            if li < X[0]:
                right = S[0]
            elif li >= X[K - 1]:
                right = S[K - 1]
            else:
                j = 0
                while X[j + 1] <= li:
                    j += 1
                right = S[j] + (S[j + 1] - S[j]) * (li - X[j]) / (X[j + 1] - X[j])
            if ui <= X[0]:
                left = S[0]
            elif ui > X[K - 1]:
                left = S[K - 1]
            else:
                j = 1
                while X[j] < ui:
                    j += 1
                left = S[j - 1] + (S[j] - S[j - 1]) * (ui - X[j - 1]) / (X[j] - X[j - 1])
        MX[0], MS[0] = li, -_WALL
        MX[1], MS[1] = li, right + 2.0 * (li - ai)
        m = 2
        for j in range(K):
            if li < X[j] < ui:
                MX[m], MS[m] = X[j], S[j] + 2.0 * (X[j] - ai)
                m += 1
        MX[m], MS[m] = ui, left + 2.0 * (ui - ai)
        MX[m + 1], MS[m + 1] = ui, _WALL
        m += 2
        # where M_i' passes -cost, 0 and +cost (it rises strictly between its walls)
        j = 0
        for level in (-cost, 0.0, cost):
            while MS[j + 1] < level:
                j += 1
            ds = MS[j + 1] - MS[j]
            x = MX[j] if ds <= 0.0 else MX[j] + (MX[j + 1] - MX[j]) * ((level - MS[j]) / ds)
            if level < 0.0:
                xlo[i] = x
            elif level == 0.0:
                x0[i] = x
            else:
                xhi[i] = x
        if i == n - 1 or not linked[i]:
            K = 0
            continue
        b = budget[i]
        # H_i' = M_i' convolved with g: capped at +-cost, falling half left by b, rising right
        X[0], S[0] = xlo[i] - b, -cost
        K = 1
        for j in range(m):
            if -cost < MS[j] < 0.0:
                X[K], S[K] = MX[j] - b, MS[j]
                K += 1
        X[K], S[K] = x0[i] - b, 0.0
        X[K + 1], S[K + 1] = x0[i] + b, 0.0
        K += 2
        for j in range(m):
            if 0.0 < MS[j] < cost:
                X[K], S[K] = MX[j] + b, MS[j]
                K += 1
        X[K], S[K] = xhi[i] + b, cost
        K += 1
    for i in range(n - 1, -1, -1):
        if i == n - 1 or not linked[i]:
            v[i] = x0[i]
        else:
            b = budget[i]
            x = min(max(x0[i], v[i + 1] - b), v[i + 1] + b)
            v[i] = min(max(x, xlo[i]), xhi[i])


#: Below this many keys, while numba is not loaded in the process, the kernel runs as Python
#: (`lipsync_core.jit`): Python takes ~8 us a key, loading numba ~0.7 s.
COMPILE_FROM_KEYS = 100_000


def solve_chain_dp(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: np.ndarray,
                   linked: np.ndarray, cost: float, compiled: bool | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Solve the program above: ``a``, ``lo``, ``hi`` one value per key (n; bounds may be
    infinite), ``budget`` (n - 1) the slope budget b of the pair (i, i + 1), ``linked`` (n - 1,
    bool) which pairs are coupled at all, ``cost`` the price of one unit of excess. Returns
    ``v`` (n) and the excess ``e`` (n - 1, zero on unlinked pairs). ``compiled``: True / False
    force numba's machine code / Python; None picks (`COMPILE_FROM_KEYS`)."""
    a = np.asarray(a, dtype=float)
    n = len(a)
    if n == 0:
        return a.copy(), np.zeros(0)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    if np.any(lo > hi):
        raise ValueError("a key's lower bound is above its upper bound")
    # The optimum lies inside the range of the data and the finite bounds (clipping every key
    # into it lowers every term and keeps every bound), so infinite bounds become its ends.
    finite = np.concatenate([a, lo[np.isfinite(lo)], hi[np.isfinite(hi)]])
    wide = float(np.max(finite) - np.min(finite)) + 1.0
    lo = np.maximum(lo, np.min(finite) - wide)
    hi = np.minimum(hi, np.max(finite) + wide)
    budget = np.maximum(np.asarray(budget, dtype=float), 0.0)
    linked = np.asarray(linked, dtype=np.bool_)
    if compiled is None:
        compiled = use_compiled(n, COMPILE_FROM_KEYS)
    cap = 6 * n + 8  # a message gains at most six knots a key (see _solve)
    if compiled:
        c = np.ascontiguousarray
        bufs = [np.empty(cap) for _ in range(4)] + [np.empty(n) for _ in range(4)]
        compile_kernel(_solve)(c(a), c(lo), c(hi), c(budget), c(linked), float(cost), *bufs)
        v = bufs[-1]
    else:
        bufs = [[0.0] * cap for _ in range(4)] + [[0.0] * n for _ in range(4)]
        _solve(a.tolist(), lo.tolist(), hi.tolist(), budget.tolist(), linked.tolist(),
               float(cost), *bufs)
        v = np.array(bufs[-1])
    excess = np.where(linked, np.maximum(np.abs(np.diff(v)) - budget, 0.0), 0.0)
    return v, excess
