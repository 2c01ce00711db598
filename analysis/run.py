"""The whole analysis: an export in, the statistics (stats.json's structure) out."""

from __future__ import annotations

import platform

from analysis.compare import many_methods, two_methods
from analysis.correlations import correlate, planned_pairs, variables
from analysis.load import StudyData
from analysis.models import models
from analysis.paper import paper_checks
from analysis.ratings import method_summary, participant_scores
from analysis.tlx import tlx_scores, tlx_summary
from analysis.vrux import component_scores, vrux_summary


def method_order(methods: list[str]) -> list[str]:
    """Baseline first (the reference), then the others in name order."""
    return sorted(methods, key=lambda m: (m != "baseline", m))


def analyze(data: StudyData, adjust: str | None = None) -> tuple[dict, dict]:
    """(stats, tables): the JSON-ready statistics and the DataFrames behind them."""
    import warnings

    with warnings.catch_warnings():
        # What cannot be computed is said in the results (reasons, notes), not as warnings.
        warnings.simplefilter("ignore")
        return _analyze(data, adjust)


def _analyze(data: StudyData, adjust: str | None) -> tuple[dict, dict]:
    import pandas
    import pingouin
    import scipy
    import statsmodels

    methods = method_order(data.methods)
    scores = participant_scores(data.ratings)
    merged, tlx_per, tlx_flags = tlx_scores(data.tlx, data.tlx_pairs)
    vr = component_scores(data.questionnaire)
    table = variables(scores, vr, tlx_per, data.participants)
    stats = {
        "format": "lipsync.stats",
        "version": 1,
        "methods": methods,
        "participants": {"analysed": int(scores["participant_id"].nunique()),
                         "excluded": [e for e in data.exclusions if e["scope"] == "all"],
                         "modes": {str(k): int(v) for k, v in
                                   data.participants["mode"].fillna("unrecorded").value_counts().items()}},
        "ratings": method_summary(scores),
        "tests": (two_methods(scores, methods[0], methods[1]) if len(methods) == 2
                  else many_methods(scores) if len(methods) > 2 else {}),
        "models": models(data.ratings, methods),
        "tlx": tlx_summary(merged, tlx_per) if len(tlx_per) else {},
        "vrux": vrux_summary(vr) if len(vr) else {},
        "correlations": correlate(table, planned_pairs(table, methods), adjust),
        "correlation_adjustment": adjust,
        "flags": tlx_flags,
        "notes": data.notes,
        "paper_checks": paper_checks(),
        "provenance": {
            "manifest": data.manifest,
            "versions": {"python": platform.python_version(), "pandas": pandas.__version__,
                         "pingouin": pingouin.__version__, "scipy": scipy.__version__,
                         "statsmodels": statsmodels.__version__},
        },
    }
    stats["notes"] = list(data.notes) + cannot_compute(stats)
    tables = {"scores": scores, "tlx_long": merged, "tlx": tlx_per, "vrux": vr, "variables": table}
    return stats, tables


def cannot_compute(stats: dict) -> list[str]:
    """Plain sentences for each result that could not be computed, and why."""
    out = []
    modes = stats["participants"]["modes"]
    if len([m for m in modes if m != "unrecorded"]) > 1 or "mixed" in modes:
        pooled = ", ".join(f"{v} {k}" for k, v in modes.items())
        out.append(f"desktop and VR participants are pooled ({pooled}); `--mode vr` or `--mode desktop` "
                   "analyses one")
    reasons = {}
    for a, t in stats["tests"].items():
        if t.get("reason"):
            reasons.setdefault(t["reason"], []).append(a)
    for why, names in reasons.items():
        out.append(f"tests between methods not computed for {', '.join(names)}: {why}")
    for kind, label in (("lmm", "mixed model"), ("ordinal", "ordinal model")):
        unfitted: dict[str, list[str]] = {}
        for a, block in stats["models"].items():
            why = block[kind].get("reason")
            if why and not (kind == "ordinal" and a == "overall"):
                unfitted.setdefault(why, []).append(a)
            elif block[kind].get("converged") is False:
                unfitted.setdefault("the fit did not converge (its estimates are shown, flagged)",
                                    []).append(a)
        for why, names in unfitted.items():
            out.append(f"{label} not fitted for {', '.join(names)}: {why}")
    notes = {b["lmm"]["note"] for b in stats["models"].values() if b["lmm"].get("note")}
    out += [f"mixed model: {n}" for n in sorted(notes)]
    uncomputed = [c for c in stats["correlations"] if c["r"] is None]
    if uncomputed:
        n = min(c["n"] for c in uncomputed)
        out.append(f"{len(uncomputed)} of {len(stats['correlations'])} correlations not computed: each needs "
                   f"at least 4 participants and some spread in both variables (smallest n here: {n})")
    for name, block in (("TLX", stats["tlx"]), ("VR UX", stats["vrux"])):
        if not block:
            out.append(f"no {name} scores: no participant has a complete {name} questionnaire")
    return out
