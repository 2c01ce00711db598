"""Tests between methods, per aspect and overall.

Two methods: paired t-test (t, df, p, 95% CI of the mean difference, and Cohen's d_av: mean
difference / root mean square of the two SDs, signed like t and the CI (pingouin gives its
size); the signed d_z, mean difference / SD of the differences, beside it for power planning)
and Wilcoxon signed-rank (W, p with the continuity correction when the normal approximation is
used, rank-biserial correlation), with Holm's correction across the seven aspects (overall is
not in the family).
More methods: repeated-measures ANOVA and Friedman per aspect, with Holm-corrected paired post
hoc tests.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats

from study_app.contract import aspects


def _pair(scores: pd.DataFrame, a: str, b: str, col: str):
    wide = scores.pivot(index="participant_id", columns="method", values=col).dropna()
    return wide[b].to_numpy(), wide[a].to_numpy()


def wilcoxon(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Wilcoxon signed-rank of x - y: (W, two-sided p, matched-pairs rank-biserial correlation).

    scipy's test with the continuity correction, as pingouin runs it; the rank-biserial is computed
    here because pingouin's wilcoxon also computes an O(n^2) effect size we do not report.
    """
    d = x - y
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.wilcoxon(x, y, correction=True)
    nz = d[d != 0]
    ranks = stats.rankdata(np.abs(nz))
    total = ranks.sum()
    rbc = float((ranks[nz > 0].sum() - ranks[nz < 0].sum()) / total) if total else 0.0
    return float(res.statistic), float(res.pvalue), rbc


MIN_N = 3  # paired participants a test needs (with 2, df = 1 and any t is noise)


def undefined(x: np.ndarray, y: np.ndarray) -> str | None:
    """Why a paired test of x against y cannot be computed, or None if it can."""
    n = len(x)
    if n < MIN_N:
        return f"needs at least {MIN_N} participants who rated both methods (has {n})"
    d = x - y
    if np.std(d, ddof=1) <= 1e-9 * max(1.0, float(np.abs(d).max())):
        return "every participant's difference is the same (SD 0), so t is undefined"
    return None


def _holm(ps: list[float | None]) -> list[float | None]:
    """Holm over the computable p-values; None stays None."""
    idx = [i for i, p in enumerate(ps) if p is not None]
    out: list[float | None] = [None] * len(ps)
    if idx:
        _, corrected = pg.multicomp([ps[i] for i in idx], method="holm")
        for i, pc in zip(idx, corrected, strict=True):
            out[i] = float(pc)
    return out


def two_methods(scores: pd.DataFrame, first: str, second: str) -> dict:
    """``{aspect: {t, df, p, cohen_d, ci95, w, p_wilcoxon, rbc, p_holm, p_wilcoxon_holm, n}}``,
    differences taken as ``second - first`` (positive: ``second`` rated higher). An aspect that
    cannot be tested has ``reason`` instead of the statistics (None)."""
    out = {}
    for a in [*aspects(), "overall"]:
        x, y = _pair(scores, first, second, a)
        why = undefined(x, y)
        if why:
            out[a] = {"t": None, "df": None, "p": None, "cohen_d": None, "ci95": [None, None],
                      "cohen_dz": None, "w": None, "p_wilcoxon": None, "rbc": None,
                      "n": int(len(x)), "difference": f"{second} - {first}", "reason": why}
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = pg.ttest(x, y, paired=True).iloc[0]
        w, p_w, rbc = wilcoxon(x, y)
        out[a] = {"t": float(t["T"]), "df": float(t["dof"]), "p": float(t["p_val"]),
                  # pingouin's d is a size; the sign is the difference's, as t's and the CI's
                  "cohen_d": float(np.copysign(abs(t["cohen_d"]), np.mean(x - y))),
                  "ci95": [float(v) for v in t["CI95"]],
                  "cohen_dz": float(np.mean(x - y) / np.std(x - y, ddof=1)) if len(x) > 1 else None,
                  "w": w, "p_wilcoxon": p_w, "rbc": rbc,
                  "n": int(len(x)), "difference": f"{second} - {first}"}
    family = aspects()
    for key, src in (("p_holm", "p"), ("p_wilcoxon_holm", "p_wilcoxon")):
        for a, pc in zip(family, _holm([out[a][src] for a in family]), strict=True):
            out[a][key] = pc
        out["overall"][key] = out["overall"][src]
    return out


def many_methods(scores: pd.DataFrame) -> dict:
    """Per aspect: repeated-measures ANOVA, Friedman, and Holm-corrected pairwise t-tests."""
    out = {}
    n = int(scores.groupby("participant_id")["method"].nunique().eq(scores["method"].nunique()).sum())
    for a in [*aspects(), "overall"]:
        if n < MIN_N:
            out[a] = {"reason": f"needs at least {MIN_N} participants who rated every method (has {n})"}
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            an = pg.rm_anova(data=scores, dv=a, within="method", subject="participant_id").iloc[0]
            fr = pg.friedman(data=scores, dv=a, within="method", subject="participant_id").iloc[0]
            post = pg.pairwise_tests(data=scores, dv=a, within="method", subject="participant_id",
                                     padjust="holm")
        out[a] = {
            "anova": {"F": float(an["F"]), "df1": float(an["ddof1"]), "df2": float(an["ddof2"]),
                      "p": float(an["p_unc"])},
            "friedman": {"q": float(fr["Q"]), "df": float(fr["ddof1"]), "p": float(fr["p_unc"])},
            "post_hoc": [{"a": r["A"], "b": r["B"], "t": float(r["T"]), "p": float(r["p_unc"]),
                          "p_holm": float(r["p_corr"])} for _, r in post.iterrows()],
        }
    return out
