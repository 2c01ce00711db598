"""The contact velocity program's solvers by size: the chain DP (compiled and as Python) against
Clarabel on the program as written.

    .venv/bin/python benchmarks/contact_qp.py

Random programs like the contact pass's (keys 30-150 ms apart, a third of them required within
+-0.02 of their value, some exactly, slope budgets for 5 travel/s); best of five, one thread.
The last columns check the DP against Clarabel: the largest value difference, and by how much
the DP's objective is below Clarabel's (>= 0: the DP is exact, Clarabel stops at its tolerance).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402
from contact_qp_oracle import solve_general_qp  # noqa: E402

from lipsync_core.methods.chain_dp import solve_chain_dp  # noqa: E402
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


def objective(v, args) -> float:
    a, _, _, b, _, cost = args
    return float(((v - a) ** 2).sum() + cost * np.maximum(np.abs(np.diff(v)) - b, 0).sum())


def best(f, runs: int = 5) -> float:
    out = np.inf
    for _ in range(runs):
        t = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t)
    return out


def main() -> None:
    solve_chain_dp(*program(3), compiled=True)  # load the compiled kernel before timing
    print("| keys | DP compiled (ms) | DP as Python (ms) | Clarabel (ms) | max value difference "
          "| Clarabel's objective above the DP's |")
    print("|---|---|---|---|---|---|")
    for n in (20, 50, 100, 200, 500, 1000, 3000, 10000):
        args = program(n, n)
        fast = best(lambda a=args: solve_chain_dp(*a, compiled=True))
        python = best(lambda a=args: solve_chain_dp(*a, compiled=False), runs=2)
        general = best(lambda a=args: solve_general_qp(*a), runs=2)
        lo, hi = args[1], args[2]
        dp_v = solve_chain_dp(*args, compiled=True)[0]
        ref_v = np.clip(solve_general_qp(*args)[0], lo, hi)
        diff = np.abs(dp_v - ref_v).max()
        gap = objective(ref_v, args) - objective(dp_v, args)
        print(f"| {n:,} | {fast * 1e3:.3f} | {python * 1e3:.2f} | {general * 1e3:.2f} | {diff:.1e} "
              f"| {gap:.1e} |")


if __name__ == "__main__":
    main()
