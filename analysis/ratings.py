"""Rating aspects per method (paper Fig. 8) and the overall rating.

Per participant and method: the mean over phrases of each aspect (percent). The overall rating is
the mean of the seven aspects with robotic, artificial and immersion_breaking reversed (100 - x).
Per method: mean, SD (n - 1) and n across participants.
"""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

from study_app.contract import aspects, reversed_aspects


def overall_rating(aspect_means: Mapping[str, float]) -> float:
    """The overall rating (percent) from the seven aspect values (percent)."""
    rev = set(reversed_aspects())
    values = [100.0 - aspect_means[a] if a in rev else aspect_means[a] for a in aspects()]
    return sum(values) / len(values)


def participant_scores(ratings: pd.DataFrame) -> pd.DataFrame:
    """One row per participant and method; a column per aspect plus ``overall`` (percent)."""
    wide = (ratings.groupby(["participant_id", "method", "aspect"])["percent"].mean()
            .unstack("aspect")[aspects()])
    rev = reversed_aspects()
    adjusted = wide.copy()
    adjusted[rev] = 100.0 - adjusted[rev]
    wide["overall"] = adjusted.mean(axis=1)
    # Means of percents are exact fractions; float noise in their last bits would break the ties
    # rank tests depend on, so round it away.
    return wide.round(9).reset_index()


def method_summary(scores: pd.DataFrame) -> dict:
    """``{method: {aspect: {mean, sd, n}}}`` with aspect including ``overall``."""
    out: dict = {}
    for method, g in scores.groupby("method"):
        out[method] = {a: {"mean": float(g[a].mean()), "sd": float(g[a].std(ddof=1)),
                           "n": int(g[a].count())} for a in [*aspects(), "overall"]}
    return out
