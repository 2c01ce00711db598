"""NASA-TLX (paper Fig. 10): weights from the 15 pairwise comparisons, weighted and raw scores.

A dimension's weight is how often it was chosen in the 15 pairs (0-5; the weights sum to 15).
Weighted score = sum(rating x weight) / 15 on the 0-20 scale; raw TLX = mean of the six ratings.
A participant whose pairs are not the 15 distinct pairs once each, or whose weights in tlx.csv
disagree with the pairs, is flagged and left out of the TLX figures.
"""

from __future__ import annotations

from itertools import combinations

import pandas as pd

from study_app.contract import tlx_dimensions


def weights_from_pairs(pairs: pd.DataFrame) -> tuple[pd.DataFrame, list[dict]]:
    """Per participant and dimension the weight (count of choices); flags for bad pair sets."""
    dims = tlx_dimensions()
    expected = {frozenset(p) for p in combinations(dims, 2)}
    flags, rows = [], []
    for pid, g in pairs.groupby("participant_id", sort=False):
        seen = [frozenset((a, b)) for a, b in zip(g["left"], g["right"], strict=True)]
        bad_choice = (~((g["chosen"] == g["left"]) | (g["chosen"] == g["right"]))).any()
        if len(seen) != 15 or set(seen) != expected or bad_choice:
            why = ("a choice is neither of its pair" if bad_choice else
                   f"{len(seen)} comparisons, {len(set(seen) & expected)} of the 15 distinct pairs")
            flags.append({"participant_id": pid, "scope": "tlx", "reason": why})
            continue
        counts = g["chosen"].value_counts()
        rows += [{"participant_id": pid, "dimension": d, "weight": int(counts.get(d, 0))} for d in dims]
    return pd.DataFrame(rows, columns=["participant_id", "dimension", "weight"]), flags


def tlx_scores(tlx: pd.DataFrame, pairs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, list[dict]]:
    """(long table of rating and weight per participant and dimension, per participant weighted
    and raw scores, flags)."""
    weights, flags = weights_from_pairs(pairs)
    merged = tlx.drop(columns=["weight"]).merge(weights, on=["participant_id", "dimension"])
    given = tlx.dropna(subset=["weight"]).merge(weights, on=["participant_id", "dimension"],
                                                suffixes=("_given", ""))
    mismatch = given[given["weight_given"].astype(float) != given["weight"]]
    for pid in mismatch["participant_id"].unique():
        flags.append({"participant_id": pid, "scope": "tlx",
                      "reason": "weights in tlx.csv differ from the pairwise choices"})
    bad = {f["participant_id"] for f in flags}
    merged = merged[~merged["participant_id"].isin(bad)]
    dims = len(tlx_dimensions())
    per = merged.assign(product=merged["rating"] * merged["weight"]).groupby("participant_id").agg(
        weighted=("product", lambda s: s.sum() / 15.0), raw=("rating", "mean"),
        dims=("rating", "count"))
    per = per[per["dims"] == dims].drop(columns="dims").reset_index()
    return merged, per, flags


def tlx_summary(merged: pd.DataFrame, per: pd.DataFrame) -> dict:
    """``{dimension: {rating_mean, rating_sd, weight_mean, weight_sd}, overall: {mean, sd, n},
    raw: {mean, sd}}``."""
    out = {}
    for d in tlx_dimensions():
        g = merged[merged["dimension"] == d]
        out[d] = {"rating_mean": float(g["rating"].mean()), "rating_sd": float(g["rating"].std(ddof=1)),
                  "weight_mean": float(g["weight"].mean()), "weight_sd": float(g["weight"].std(ddof=1))}
    out["overall"] = {"mean": float(per["weighted"].mean()), "sd": float(per["weighted"].std(ddof=1)),
                      "n": int(len(per))}
    out["raw"] = {"mean": float(per["raw"].mean()), "sd": float(per["raw"].std(ddof=1))}
    return out
