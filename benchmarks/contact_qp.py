"""The contact velocity program's two solvers by size: the chain interior point against Clarabel.

    .venv/bin/python benchmarks/contact_qp.py

Random programs like the contact pass's (keys 30-150 ms apart, a third of them required within
+-0.02 of their value, some exactly, slope budgets for 5 travel/s); best of five, one thread.
`lipsync_core.methods.contact_qp.CHAIN_FROM_KEYS` is set from the crossing.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402

from lipsync_core.methods.contact_qp import CHAIN_FROM_KEYS, solve_chain_qp, solve_general_qp  # noqa: E402
from lipsync_core.methods.velocity import EXCESS_COST  # noqa: E402


def program(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.03, 0.15, n))
    v = rng.uniform(-1, 1, n) * rng.uniform(0.05, 1.0)
    lo, hi = np.full(n, -1.0), np.full(n, 1.0)
    req = rng.random(n) < 1 / 3
    lo[req], hi[req] = v[req] - 0.02, v[req] + 0.02
    exact = req & (rng.random(n) < 0.3)
    lo[exact] = hi[exact] = v[exact]
    return v, lo, hi, 2 / 3 * 5.0 * np.diff(t), np.ones(n - 1, dtype=bool), EXCESS_COST


def best(f, runs: int = 5) -> float:
    out = np.inf
    for _ in range(runs):
        t = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t)
    return out


def main() -> None:
    print(f"the contact pass uses the chain solver from {CHAIN_FROM_KEYS} keys on\n")
    print("| keys | chain (ms) | Clarabel (ms) | max value difference |")
    print("|---|---|---|---|")
    for n in (20, 50, 100, 200, 300, 500, 1000, 3000, 10000):
        args = program(n, n)
        chain = best(lambda a=args: solve_chain_qp(*a))
        general = best(lambda a=args: solve_general_qp(*a))
        lo, hi = args[1], args[2]
        chain_v = np.clip(solve_chain_qp(*args)[0], lo, hi)
        diff = np.abs(chain_v - np.clip(solve_general_qp(*args)[0], lo, hi)).max()
        print(f"| {n:,} | {chain * 1e3:.2f} | {general * 1e3:.2f} | {diff:.1e} |")


if __name__ == "__main__":
    main()
