"""Trial orders: seeded random, random with no phrase twice in a row, and balanced Latin squares.

Conditions are (phrase, method) pairs. Every order is reproducible from what the store keeps:
the scheme, the participant's seed (random schemes) or enrolment index (Latin square).
"""

from __future__ import annotations

import numpy as np

SCHEMES = ("random", "random_no_repeat", "latin_square")


def williams_rows(n: int) -> list[list[int]]:
    """A Williams design for n conditions: each condition once per position and each ordered
    pair adjacent equally often (n rows for even n, 2n for odd n, the second half mirrored)."""
    first = [0]
    lo, hi = 1, n - 1
    take_lo = True
    while len(first) < n:
        first.append(lo if take_lo else hi)
        lo, hi = (lo + 1, hi) if take_lo else (lo, hi - 1)
        take_lo = not take_lo
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def trial_order(conditions: list[tuple[str, str]], scheme: str, seed: int | None = None,
                enrolment_index: int | None = None) -> list[tuple[str, str]]:
    """The order of ``conditions`` for one participant."""
    n = len(conditions)
    if scheme == "latin_square":
        if enrolment_index is None:
            raise ValueError("latin_square needs the participant's enrolment index")
        rows = williams_rows(n)
        return [conditions[i] for i in rows[enrolment_index % len(rows)]]
    if seed is None:
        raise ValueError(f"{scheme} needs the participant's seed")
    rng = np.random.default_rng(seed)
    if scheme == "random":
        return [conditions[i] for i in rng.permutation(n)]
    if scheme == "random_no_repeat":
        phrases = {p for p, _ in conditions}
        counts = {p: sum(1 for q, _ in conditions if q == p) for p in phrases}
        if max(counts.values()) > (n + 1) // 2:
            raise ValueError("no order avoids repeating a phrase: one phrase has too many trials")
        for _ in range(10000):  # rejection sampling: uniform over the valid orders
            order = [conditions[i] for i in rng.permutation(n)]
            if all(a[0] != b[0] for a, b in zip(order, order[1:], strict=False)):
                return order
        raise RuntimeError("could not find an order without repeats")  # pragma: no cover
    raise ValueError(f"unknown ordering scheme {scheme!r} (expected one of {', '.join(SCHEMES)})")
