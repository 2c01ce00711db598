"""Pearson correlations of section V-B: r, two-tailed p, n and 95% CI (pingouin), marked at .05,
.01 and .005, optionally corrected (Holm or Benjamini-Hochberg FDR) across the whole list.

Variables are named ``<aspect>.<method>`` (``overall.baseline``, ``natural.constraint``),
``vrux.<component>``, ``tlx.overall`` and ``demographics.daily_computer_use``.
"""

from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np
import pandas as pd
import pingouin as pg

from study_app.contract import aspects

MARKS = ((0.005, "***"), (0.01, "**"), (0.05, "*"))


def variables(scores: pd.DataFrame, vrux: pd.DataFrame, tlx_per: pd.DataFrame,
              participants: pd.DataFrame) -> pd.DataFrame:
    """One row per participant, one column per named variable."""
    cols = [*aspects(), "overall"]
    wide = scores.pivot(index="participant_id", columns="method", values=cols)
    wide.columns = [f"{a}.{m}" for a, m in wide.columns]
    v = vrux.set_index("participant_id").add_prefix("vrux.")
    t = tlx_per.set_index("participant_id")[["weighted"]].rename(columns={"weighted": "tlx.overall"})
    d = participants.set_index("participant_id")[["daily_computer_use"]].astype(float)
    d.columns = ["demographics.daily_computer_use"]
    return wide.join(v, how="left").join(t, how="left").join(d, how="left")


def planned_pairs(table: pd.DataFrame, methods: list[str]) -> list[tuple[str, str]]:
    """The pairs the paper examines, each once."""
    cols = [*aspects(), "overall"]
    pairs: list[tuple[str, str]] = []
    for m1, m2 in combinations(methods, 2):
        pairs.append((f"overall.{m1}", f"overall.{m2}"))
        pairs += [(f"{a}.{m1}", f"{a}.{m2}") for a in aspects()]
    for m in methods:
        pairs += [(f"{a}.{m}", f"{b}.{m}") for a, b in combinations(aspects(), 2)]
        pairs += [(f"{a}.{m}", "overall." + m) for a in aspects()]
    others = [c for c in table.columns if c.startswith(("vrux.", "tlx."))]
    pairs += [(o, f"{a}.{m}") for o in others for m in methods for a in cols]
    vr = [c for c in table.columns if c.startswith("vrux.")]
    pairs += list(combinations(vr, 2))
    dcu = "demographics.daily_computer_use"
    if dcu in table.columns:
        pairs += [(dcu, c) for c in table.columns if c != dcu]
    seen, out = set(), []
    for x, y in pairs:
        if x in table.columns and y in table.columns and frozenset((x, y)) not in seen:
            seen.add(frozenset((x, y)))
            out.append((x, y))
    return out


def mark(p: float) -> str:
    for level, m in MARKS:
        if p < level:
            return m
    return ""


def correlate(table: pd.DataFrame, pairs: list[tuple[str, str]], adjust: str | None = None) -> list[dict]:
    """``[{x, y, r, p, n, ci95, mark[, p_adjusted]}]`` for ``pairs`` of ``table``'s columns."""
    out = []
    for x, y in pairs:
        sub = table[[x, y]].dropna()
        if len(sub) < 4 or sub[x].std() == 0 or sub[y].std() == 0:
            out.append({"x": x, "y": y, "r": None, "p": None, "n": int(len(sub)), "ci95": None,
                        "mark": ""})
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = pg.corr(sub[x].to_numpy(), sub[y].to_numpy()).iloc[0]
        p = float(c["p_val"])
        out.append({"x": x, "y": y, "r": float(c["r"]), "p": p, "n": int(c["n"]),
                    "ci95": [float(v) for v in c["CI95"]], "mark": mark(p)})
    if adjust:
        idx = [i for i, c in enumerate(out) if c["p"] is not None]
        _, corrected = pg.multicomp(np.array([out[i]["p"] for i in idx]), method=adjust)
        for i, pc in zip(idx, corrected, strict=True):
            out[i]["p_adjusted"] = float(pc)
            out[i]["mark"] = mark(float(pc))
    return out
