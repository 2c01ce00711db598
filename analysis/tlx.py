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
    expected = {"|".join(sorted(p)) for p in combinations(dims, 2)}
    key = pd.Series(["|".join(sorted(ab)) for ab in zip(pairs["left"], pairs["right"], strict=True)],
                    index=pairs.index)
    stat = pd.DataFrame({
        "participant_id": pairs["participant_id"],
        "valid_pair": key.isin(expected),
        "bad_choice": ~((pairs["chosen"] == pairs["left"]) | (pairs["chosen"] == pairs["right"])),
        "key": key,
    }).groupby("participant_id", sort=False).agg(
        rows=("key", "size"), distinct=("key", "nunique"), valid=("valid_pair", "sum"),
        bad_choice=("bad_choice", "any"))
    ok = (stat["rows"] == 15) & (stat["distinct"] == 15) & (stat["valid"] == 15) & ~stat["bad_choice"]
    flags = []
    for pid, row in stat[~ok].iterrows():
        why = ("a choice is neither of its pair" if row["bad_choice"] else
               f"{row['rows']} comparisons, {row['valid']} valid, {row['distinct']} distinct "
               "(expected the 15 distinct pairs once each)")
        flags.append({"participant_id": pid, "scope": "tlx", "reason": why})
    good = pairs[pairs["participant_id"].isin(stat.index[ok])]
    counts = good.groupby(["participant_id", "chosen"]).size().unstack(fill_value=0)
    counts = counts.reindex(columns=dims, fill_value=0)
    weights = counts.stack().rename("weight").reset_index().rename(columns={"chosen": "dimension"})
    weights["weight"] = weights["weight"].astype(int)
    return weights[["participant_id", "dimension", "weight"]], flags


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
