"""Both models of every rating aspect: the linear mixed model (`analysis.lmm`) and the ordinal
cumulative-link model (`analysis.ordinal`), per aspect and for the overall mean."""

from __future__ import annotations

import pandas as pd

from analysis.lmm import lmm, trial_points
from analysis.ordinal import ordinal
from study_app.contract import aspects


def models(ratings: pd.DataFrame, methods: list[str]) -> dict:
    """``{aspect: {"lmm": ..., "ordinal": ...}}`` for the seven aspects and ``overall``."""
    trials, top = trial_points(ratings)
    out = {}
    for a in aspects():
        out[a] = {"lmm": lmm(trials, a, methods, top), "ordinal": ordinal(ratings, a, methods)}
    out["overall"] = {"lmm": lmm(trials, "overall", methods, top),
                      "ordinal": {"reason": "the overall rating is a mean of seven aspects, not one "
                                            "ordinal response; see each aspect's"}}
    return out
