"""VR UX questionnaire (Tcha-Tokey et al.; paper Fig. 9): component scores as percent of scale.

An item's response is reverse keyed where marked (min + max - x), then scaled to percent of its
scale ((x - min) / (max - min) x 100); a component's score is the mean of its items.
"""

from __future__ import annotations

import pandas as pd

from study_app.contract import vrux_components


def component_scores(questionnaire: pd.DataFrame) -> pd.DataFrame:
    """One row per participant, a column per VR UX component present (percent)."""
    q = questionnaire[questionnaire["instrument"] == "vrux"]
    lo, hi = q["scale_min"], q["scale_max"]
    x = q["response"].where(~q["reverse_keyed"].astype(bool), lo + hi - q["response"])
    pct = q.assign(percent=(x - lo) / (hi - lo) * 100.0)
    wide = pct.groupby(["participant_id", "component"])["percent"].mean().unstack("component")
    return wide[[c for c in vrux_components() if c in wide.columns]].reset_index()


def vrux_summary(scores: pd.DataFrame) -> dict:
    """``{component: {mean, sd, n}}``."""
    return {c: {"mean": float(scores[c].mean()), "sd": float(scores[c].std(ddof=1)),
                "n": int(scores[c].count())} for c in scores.columns if c != "participant_id"}
