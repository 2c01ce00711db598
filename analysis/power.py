"""Power by simulation: how many participants a study needs to detect a method effect.

Each simulated study draws its ratings from the generative model of `analysis.simulate`
(`responses`: personal standards, phrase shifts, the method effect, presence lifting the
constraint method, per-rating noise), for ``n`` participants who rate every phrase with both
methods, and runs the tests the analysis runs on the overall rating: the paired t-test and the
Wilcoxon signed-rank test on participant means (`analysis.compare`), and the crossed linear
mixed model (`analysis.lmm.lmm_balanced`, the analysis's own fit for a complete design).
Power is the share of studies whose two-sided p is below ``alpha``, with a Wilson 95% interval.

Every simulated study has its own seed, derived from the run's seed and its (size, index), so a
run is reproducible to the bit whatever the number of worker processes.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import replace

import numpy as np
from scipy import stats

from analysis.compare import wilcoxon
from analysis.lmm import Z95, lmm_balanced
from analysis.simulate import METHODS, Model, responses, reversed_mask
from lipsync_core.errors import InputError

TESTS = ("t_test", "wilcoxon", "lmm")
CHUNK = 25  # simulated studies per task sent to a worker


def study_pvalues(rng: np.random.Generator, n: int, phrases: int, model: Model,
                  top: int = 6) -> tuple[dict[str, float], float]:
    """One simulated study: the p of each of `TESTS` for the method effect on the overall
    rating, and the study's d_z (mean participant difference / its SD)."""
    standard = rng.normal(0, model.participant_sd, n)
    presence = rng.normal(0, 1, n)
    resp = responses(rng, standard, presence, phrases, METHODS, model, top).astype(float)
    overall = np.where(reversed_mask(), top - resp, resp).mean(axis=-1)  # (n, phrases, 2) in scale points
    means = overall.mean(axis=1)
    diff = means[:, 1] - means[:, 0]
    sd = diff.std(ddof=1)
    if sd > 0:
        t = diff.mean() / (sd / np.sqrt(n))
        p_t = float(2 * stats.t.sf(abs(t), n - 1))
        _, p_w, _ = wilcoxon(means[:, 1], means[:, 0])
    else:
        p_t = p_w = 1.0
    fit = lmm_balanced(overall)
    t_lmm = fit["estimate"] / fit["se"] if fit["se"] > 0 else 0.0
    p_lmm = float(2 * stats.t.sf(abs(t_lmm), fit["df"]))
    return {"t_test": p_t, "wilcoxon": float(p_w), "lmm": p_lmm}, float(diff.mean() / sd) if sd > 0 else 0.0


def _chunk(args) -> tuple[int, np.ndarray, np.ndarray]:
    size_index, n, first, count, seed, phrases, model, alpha = args
    rejected = np.zeros(len(TESTS), dtype=int)
    dz = np.zeros(count)
    for i in range(count):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(size_index, first + i)))
        ps, dz[i] = study_pvalues(rng, n, phrases, model)
        rejected += np.array([ps[t] < alpha for t in TESTS])
    return size_index, rejected, dz


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson 95% interval of a proportion k / n."""
    if n == 0:
        return 0.0, 1.0
    z = Z95
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def power_curve(sizes: list[int], effect: float, phrases: int = 3, icc: float | None = None,
                sims: int = 500, seed: int = 0, alpha: float = 0.05, jobs: int = 1,
                progress: Callable[[int, int], None] | None = None, model: Model | None = None) -> dict:
    """Power of each of `TESTS` at each participant count in ``sizes``: a JSON-ready dict with
    ``rows`` (n, power and Wilson interval per test), ``smallest_n`` (the first size reaching
    80% and 90% per test, None when none does) and the model's parameters."""
    model = replace(model or Model(), effect=effect)
    if icc is not None:
        model = model.with_icc(icc)
    tasks = [(si, n, first, min(CHUNK, sims - first), seed, phrases, model, alpha)
             for si, n in enumerate(sizes) for first in range(0, sims, CHUNK)]
    rejected = np.zeros((len(sizes), len(TESTS)), dtype=int)
    dz = [[] for _ in sizes]
    with ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else nullcontext() as pool:
        results = pool.map(_chunk, tasks) if pool else map(_chunk, tasks)
        for done, (si, rej, d) in enumerate(results, 1):
            rejected[si] += rej
            dz[si].append(d)
            if progress:
                progress(done, len(tasks))
    rows = []
    for si, n in enumerate(sizes):
        row = {"participants": n, "sims": sims}
        for ti, test in enumerate(TESTS):
            k = int(rejected[si, ti])
            row[test] = k / sims
            row[f"{test}_ci95"] = list(wilson(k, sims))
        rows.append(row)
    smallest = {test: {str(level): next((r["participants"] for r in rows if r[test] >= level), None)
                       for level in (0.8, 0.9)} for test in TESTS}
    all_dz = np.concatenate([np.concatenate(d) for d in dz])
    return {"format": "lipsync.power", "version": 1, "effect_points": effect,
            "effect_percent": effect / 6 * 100, "phrases": phrases, "alpha": alpha, "sims": sims,
            "seed": seed, "model": {**model.__dict__, "icc": model.icc},
            "implied_dz": float(all_dz.mean()), "rows": rows, "smallest_n": smallest}


def parse_sizes(text: str) -> list[int]:
    """``N1..N2`` (six sizes from N1 to N2), ``N1..N2:STEP``, or ``N1,N2,...``."""
    try:
        if ".." in text:
            lo_s, _, rest = text.partition("..")
            hi_s, _, step_s = rest.partition(":")
            lo, hi = int(lo_s), int(hi_s)
            if hi < lo:
                raise ValueError
            sizes = (list(range(lo, hi + 1, int(step_s))) if step_s
                     else sorted({int(round(v)) for v in np.linspace(lo, hi, 6)}))
        else:
            sizes = sorted({int(v) for v in text.split(",")})
    except ValueError:
        raise InputError(f"expected N1..N2, N1..N2:STEP or N1,N2,..., got {text!r}",
                         "--participants") from None
    if not sizes or sizes[0] < 3:
        raise InputError(f"each size needs at least 3 participants, got {text!r}", "--participants")
    return sizes
