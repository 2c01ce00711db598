"""The linear mixed model a reviewer asks for beside the paired tests, with participants and
phrases as crossed random effects (the ordinal model of the raw responses is `analysis.ordinal`;
`analysis.models` runs both per aspect).

Linear mixed model, per aspect and for the overall rating, on the trial-level ratings in scale
points (0 .. scale_points - 1; the overall rating is the trial's mean of the seven aspects with
the reversed ones flipped, as `ratings.overall_rating`)::

    rating ~ method + (1 | participant) + (1 | phrase) + (0 + method | participant)

The phrases are a sample of speech, not the population (Judd, Westfall & Kenny 2012), so they
are random; the by-participant method slope (independent of the intercept, method coded centred
within the design) is the one the design requires (Barr et al. 2013: each participant sees both
methods on every phrase); without it the method's standard error ignores that participants
differ in how much they prefer a method. Method effects are treatment-coded against the first
method (the baseline), in scale points and in percent of the scale, with a 95% CI and p. Fitted
by REML: exactly, in closed form, for a complete balanced design (every participant rates every
phrase with both of two methods once: REML is then the ANOVA estimator with any negative
component pooled into the residual, and the method's t has exact degrees of freedom, n - 1 when
the participant-by-method variance is positive, the paired t-test's; the residual variance has
an exact chi-square CI and each positive component a Satterthwaite one); otherwise by statsmodels
MixedLM with the crossed effects as variance components of one group, and a Wald z (statsmodels
gives no degrees of freedom; with few participants z is liberal). With one
phrase the phrase and slope variances cannot be told from the residual, and the model is
``rating ~ method + (1 | participant)``; the result says so.

The ordinal model of the raw responses is `analysis.ordinal`'s.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from study_app.contract import aspects, reversed_aspects

Z95 = 1.959963984540054  # the normal quantile of a two-sided 95% interval
#: Participants a model needs (fewer: variance components are noise).
MIN_PARTICIPANTS = 3
#: Rows above which statsmodels' dense crossed fit is not attempted on an unbalanced design.
MAX_DENSE_ROWS = 4000


def trial_points(ratings: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """One row per participant, phrase and method: a column per aspect and ``overall`` in scale
    points, and the scale's top point. A trial missing an aspect has no overall."""
    tops = (ratings["scale_points"] - 1).unique()
    top = int(tops.max()) if len(tops) else 6
    wide = (ratings.groupby(["participant_id", "phrase_id", "method", "aspect"])["response"].mean()
            .unstack("aspect").reindex(columns=aspects()))
    flipped = wide.copy()
    rev = reversed_aspects()
    flipped[rev] = top - flipped[rev]
    wide["overall"] = flipped.mean(axis=1, skipna=False)
    return wide.reset_index(), top


def _effect(estimate: float, se: float, top: int, df: float | None = None) -> dict:
    """A method effect in scale points and percent; with ``df`` p and CI from t on ``df``
    degrees of freedom, else from the normal (Wald z)."""
    z = estimate / se if se > 0 else float("nan")
    q = float(stats.t.ppf(0.975, df)) if df else Z95
    lo, hi = estimate - q * se, estimate + q * se
    tail = stats.t.sf(abs(z), df) if df else stats.norm.sf(abs(z))
    return {"estimate": float(estimate), "se": float(se), ("t" if df else "z"): float(z),
            "df": float(df) if df else None,
            "p": float(2 * tail) if np.isfinite(z) else None,
            "ci95": [float(lo), float(hi)], "estimate_percent": float(estimate / top * 100),
            "ci95_percent": [float(lo / top * 100), float(hi / top * 100)]}


def _balanced(d: pd.DataFrame, methods: list[str]) -> bool:
    if len(methods) != 2:
        return False
    counts = d.groupby(["participant_id", "phrase_id", "method"]).size()
    cells = d["participant_id"].nunique() * d["phrase_id"].nunique() * 2
    return len(counts) == cells == len(d) and bool((counts == 1).all())


def lmm_balanced(y: np.ndarray) -> dict:
    """Exact REML of the crossed model for a complete balanced design: ``y`` shaped
    (participants, phrases, 2 methods). Returns the method effect (method 1 - method 0), its SE
    and the variance components (scale points squared)."""
    n, k, _ = y.shape
    grand = y.mean()
    p_mean, j_mean, m_mean = y.mean(axis=(1, 2)), y.mean(axis=(0, 2)), y.mean(axis=(0, 1))
    pm_mean = y.mean(axis=1)
    ss_p = 2 * k * ((p_mean - grand) ** 2).sum()
    ss_j = 2 * n * ((j_mean - grand) ** 2).sum()
    inter = pm_mean - p_mean[:, None] - m_mean[None, :] + grand
    ss_pm = k * (inter ** 2).sum()
    fitted = (p_mean[:, None, None] + j_mean[None, :, None] + m_mean[None, None, :] - 2 * grand
              + inter[:, None, :])
    ss_e = ((y - fitted) ** 2).sum()
    # REML for orthogonal strata: each stratum's expected mean square is at least the residual's;
    # a stratum whose mean square falls below the pooled residual joins it (its component is 0).
    if k == 1:  # rating ~ method + (1 | participant): participant-by-method is the residual
        strata = {"participant": [ss_p, n - 1, 2 * k]}
        pooled_ss, pooled_df = ss_pm, n - 1
    else:
        strata = {"participant": [ss_p, n - 1, 2 * k], "phrase": [ss_j, k - 1, 2 * n],
                  "slope": [ss_pm, n - 1, k / 2]}
        pooled_ss, pooled_df = ss_e, (2 * n - 1) * (k - 1)
    zero: set[str] = set()
    while True:
        resid = pooled_ss / pooled_df
        low = [s for s, (ss, df, _) in strata.items() if s not in zero and df and ss / df < resid]
        if not low:
            break
        for s in low:
            zero.add(s)
            pooled_ss += strata[s][0]
            pooled_df += strata[s][1]
    var, ci = {}, {}
    for s, (ss, df, mult) in strata.items():
        var[s] = 0.0 if s in zero or not df else (ss / df - resid) / mult
        ci[s] = _satterthwaite_ci(ss / df, df, resid, pooled_df, mult) if var[s] > 0 else None
    ci["residual"] = [float(pooled_ss / stats.chi2.ppf(0.975, pooled_df)),
                      float(pooled_ss / stats.chi2.ppf(0.025, pooled_df))]
    # The method's error stratum: participant-by-method, or the pooled residual it joined; its
    # degrees of freedom are the exact (Satterthwaite) ones of the method's t.
    lam_pm, df = (resid, pooled_df) if k == 1 or "slope" in zero else (ss_pm / (n - 1), n - 1)
    return {"estimate": float(m_mean[1] - m_mean[0]), "se": float(np.sqrt(2 * lam_pm / (n * k))),
            "df": float(df),
            "variance": {"participant": float(var["participant"]),
                         "phrase": float(var["phrase"]) if "phrase" in var else None,
                         "participant_method": float(var["slope"]) if "slope" in var else None,
                         "residual": float(resid)},
            "variance_ci95": {"participant": ci["participant"], "phrase": ci.get("phrase"),
                              "participant_method": ci.get("slope"), "residual": ci["residual"]},
            "boundary": sorted(zero)}


def _satterthwaite_ci(ms: float, df: float, ms_e: float, df_e: float, mult: float) -> list[float] | None:
    """95% CI of the component (ms - ms_e) / mult: chi-square on Satterthwaite's degrees of
    freedom (Burdick & Graybill 1992); approximate, and liberal when ``df`` is small (few phrases)."""
    est = (ms - ms_e) / mult
    df_s = (ms - ms_e) ** 2 / (ms ** 2 / df + ms_e ** 2 / df_e)
    if df_s < 1:  # an estimate this close to 0 has no useful interval (its upper end runs off)
        return None
    return [float(df_s * est / stats.chi2.ppf(0.975, df_s)), float(df_s * est / stats.chi2.ppf(0.025, df_s))]


def _lmm_statsmodels(d: pd.DataFrame, col: str, methods: list[str], crossed: bool) -> dict:
    from statsmodels.regression.mixed_linear_model import MixedLM, VCSpec

    y = d[col].to_numpy(float)
    part = pd.Categorical(d["participant_id"]).codes
    n = part.max() + 1
    dummies = np.column_stack([(d["method"] == m).to_numpy(float) for m in methods[1:]])
    x = np.column_stack([np.ones(len(y)), dummies])
    onehot_p = np.eye(n)[part]
    vc = {"participant": {0: onehot_p}}
    if crossed:
        phr = pd.Categorical(d["phrase_id"]).codes
        vc["phrase"] = {0: np.eye(phr.max() + 1)[phr]}
        centred = dummies - dummies.mean(axis=0)
        for i, m in enumerate(methods[1:]):
            vc[f"participant_method:{m}" if len(methods) > 2 else "participant_method"] = {
                0: onehot_p * centred[:, [i]]}
    names = list(vc)
    spec = VCSpec(names, [[[f"{k}{j}" for j in range(vc[k][0].shape[1])]] for k in names],
                  [[vc[k][0]] for k in names])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = MixedLM(y, x, groups=np.zeros(len(y)), exog_vc=spec)
        res = model.fit(reml=True)
    variance = {name: float(v) for name, v in zip(names, np.atleast_1d(res.vcomp), strict=True)}
    variance["residual"] = float(res.scale)
    effects = {m: (float(res.fe_params[i + 1]), float(res.bse_fe[i + 1])) for i, m in enumerate(methods[1:])}
    msgs = sorted({str(w.message).split("\n")[0] for w in caught})
    return {"effects": effects, "variance": variance, "converged": bool(res.converged), "warnings": msgs}


def lmm(trials: pd.DataFrame, col: str, methods: list[str], top: int) -> dict:
    """The crossed linear mixed model of ``col`` (scale points) on ``methods`` (first: the
    reference); see the module docstring. A ``reason`` instead of estimates when not fitted."""
    d = trials.dropna(subset=[col])
    n_p, n_ph = d["participant_id"].nunique(), d["phrase_id"].nunique()
    out: dict = {"n_obs": len(d), "n_participants": n_p, "n_phrases": n_ph, "reference": methods[0]}
    if len(methods) < 2:
        return {**out, "reason": "one method: there is no method effect to estimate"}
    if n_p < MIN_PARTICIPANTS:
        return {**out, "reason": f"needs at least {MIN_PARTICIPANTS} participants (has {n_p})"}
    if float(d[col].std(ddof=0)) == 0.0:
        return {**out, "reason": "every rating is the same: there is no variance to model"}
    crossed = n_ph > 1
    out["formula"] = ("rating ~ method + (1 | participant) + (1 | phrase) + (0 + method | participant)"
                      if crossed else "rating ~ method + (1 | participant)")
    if not crossed:
        out["note"] = ("one phrase: the phrase and participant-by-method variances cannot be told from "
                       "the residual, so the model has participants as its only random effect")
    if _balanced(d, methods):
        y = (d.assign(_m=(d["method"] == methods[1]).astype(int))
             .sort_values(["participant_id", "phrase_id", "_m"])[col].to_numpy(float)
             .reshape(n_p, n_ph, 2))
        fit = lmm_balanced(y)
        out.update(fit="REML, closed form (complete balanced design)", converged=True, warnings=[],
                   effects={methods[1]: _effect(fit["estimate"], fit["se"], top, fit["df"])},
                   variance=fit["variance"], variance_ci95=fit["variance_ci95"],
                   boundary=[{"slope": "participant_method"}.get(b, b) for b in fit["boundary"]])
        return out
    if len(d) > MAX_DENSE_ROWS:
        return {**out, "reason": f"unbalanced design with {len(d)} trials: the crossed model's dense fit "
                                 f"is not attempted above {MAX_DENSE_ROWS} (a complete design fits in "
                                 "closed form at any size)"}
    try:
        fit = _lmm_statsmodels(d, col, methods, crossed)
    except (np.linalg.LinAlgError, ValueError) as e:
        return {**out, "reason": f"the model could not be fitted ({e})"}
    out.update(fit="REML, statsmodels MixedLM", converged=fit["converged"], warnings=fit["warnings"],
               effects={m: _effect(est, se, top) for m, (est, se) in fit["effects"].items()},
               variance=fit["variance"], variance_ci95=None,  # statsmodels' own SEs for them mislead
               boundary=[k for k, v in fit["variance"].items() if k != "residual" and v <= 1e-8])
    if not all(np.isfinite(e["se"]) and e["se"] > 0 for e in out["effects"].values()):
        return {**out, "effects": {}, "reason": "the fit gave no finite standard error for the method"}
    return out
